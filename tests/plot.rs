//! Figures from files (`smal::plot`): run directories found and grouped by seed, curves
//! resampled, smoothed and averaged, and every chart kind written as PNG and SVG with its text
//! in it, from synthetic runs and synthetic data.

use smal::plot::curves::{common_grid, resample, smooth, Source};
use smal::plot::graph::{circle_layout, suggested_height};
use smal::plot::{
    bar_plot, find_runs, graph_plot, group_by_seed, learning_curves, line_plot, scatter_plot, Band,
    BarSeries, CurveOptions, Edge, GraphPanel, Metric, Node, PlotError, PlotSpec, ScatterPoint,
    ScatterSeries, Series, Table,
};
use std::path::{Path, PathBuf};

/// Writes a run directory `parent/{env}__{algo}__{seed}__1`: `config.toml` with `[run]` and an
/// `[smal]` table holding `lambda`, `episodes.csv` with `team_return = f(step)` and
/// `reward/food = step / 1000`, `updates.csv` with `entropy` and `edges`.
fn write_run(
    parent: &Path,
    algo: &str,
    seed: u64,
    lambda: f64,
    steps: &[u64],
    f: impl Fn(u64) -> f64,
) -> PathBuf {
    let dir = parent.join(format!("waterworld__{algo}__{seed}__1"));
    std::fs::create_dir_all(&dir).unwrap();
    let config = format!(
        "[env]\n\n[run]\nalgo = \"{algo}\"\nenv = \"waterworld\"\nseed = {seed}\nsteps = 3000\n\n\
         [{algo}]\nlambda = {lambda:?}\nhidden = 128\n"
    );
    std::fs::write(dir.join("config.toml"), config).unwrap();
    let mut ep = String::from(
        "episode,step,length,team_return,agent_return,reward/food,reward/thrust,edges\n",
    );
    for (k, &s) in steps.iter().enumerate() {
        let r = f(s);
        ep.push_str(&format!(
            "{k},{s},500,{r:?},{:?},{:?},-1.0,11.5\n",
            r / 4.0,
            s as f64 / 1000.0
        ));
    }
    std::fs::write(dir.join("episodes.csv"), ep).unwrap();
    let mut up = String::from("update,step,critic_loss,entropy,edges,sps\n");
    for (k, &s) in steps.iter().enumerate() {
        up.push_str(&format!("{k},{s},0.5,{:?},3.0,700.0\n", -(s as f64) / 1e4));
    }
    std::fs::write(dir.join("updates.csv"), up).unwrap();
    dir
}

const STEPS: [u64; 6] = [500, 1000, 1500, 2000, 2500, 3000];

/// Two seeds of one config under `root/runs/a` and `root/runs/deeper/b`.
fn two_seeds(root: &Path) -> PathBuf {
    let runs = root.join("runs");
    write_run(&runs.join("a"), "smal", 0, 0.0, &STEPS, |s| {
        s as f64 / 100.0
    });
    write_run(&runs.join("deeper/b"), "smal", 1, 0.0, &STEPS, |s| {
        s as f64 / 100.0 + 2.0
    });
    runs
}

fn metric(s: &str) -> Metric {
    s.parse().unwrap()
}

/// The decoded PNG and how many of its pixels are not white.
fn png_ink(path: &Path) -> (image::RgbImage, usize) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    let img = image::load_from_memory(&bytes).unwrap().to_rgb8();
    let ink = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    (img, ink)
}

#[test]
fn two_seeds_make_one_curve_written_as_png_and_svg_with_their_text() {
    let tmp = tempfile::tempdir().unwrap();
    let runs = find_runs(&[two_seeds(tmp.path())]).unwrap();
    assert_eq!(runs.len(), 2, "found in nested folders");
    let groups = group_by_seed(runs);
    assert_eq!(groups.len(), 1);
    assert_eq!(groups[0].seeds(), vec![0, 1]);
    assert_eq!(groups[0].label, "waterworld · smal (2 seeds)");

    let (series, spec) =
        learning_curves(&groups, &metric("team_return"), &CurveOptions::default()).unwrap();
    let s = &series[0];
    // same steps in both runs: the grid is those steps, the mean is f + 1, the band ±1
    assert_eq!(s.x, STEPS.iter().map(|&v| v as f64).collect::<Vec<_>>());
    let (lo, hi) = s.band.as_ref().unwrap();
    for (i, &x) in s.x.iter().enumerate() {
        assert_eq!(s.y[i], x / 100.0 + 1.0);
        assert_eq!((lo[i], hi[i]), (x / 100.0, x / 100.0 + 2.0));
    }
    assert_eq!(spec.x_label, "env steps");
    assert_eq!(spec.title, "Team return on waterworld");

    let out = tmp.path().join("out");
    let png = line_plot(&series, &spec, Band::MinMax.legend(), &out.join("r.png")).unwrap();
    let svg = line_plot(&series, &spec, Band::MinMax.legend(), &out.join("r.svg")).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    for needle in [
        "Team return on waterworld",
        "env steps",
        "team return (reward per episode)",
        "waterworld · smal (2 seeds)",
        "shaded: min–max over seeds",
        "DejaVu Sans",
    ] {
        assert!(text.contains(needle), "{needle:?} not in the SVG");
    }
    let (img, ink) = png_ink(&png);
    assert_eq!(img.dimensions(), (960, 560));
    assert!(ink > 960 * 560 / 100, "only {ink} drawn pixels");
    // the line is drawn in the first Okabe–Ito colour, blue #0072B2
    let blue = img.pixels().filter(|p| p.0 == [0x00, 0x72, 0xB2]).count();
    assert!(blue > 200, "{blue} pixels of the series colour");
}

#[test]
fn text_reaches_the_png() {
    // the same chart titled " " and "Title Text": the layout is the same, so the images differ
    // exactly where the title's glyphs are rasterised (a font that failed to load would draw
    // nothing there)
    let tmp = tempfile::tempdir().unwrap();
    let series = [Series::new("a", vec![0.0, 1.0], vec![0.0, 1.0])];
    let mut spec = PlotSpec::new(" ", "x (m)", "y (m)");
    let blank = line_plot(&series, &spec, None, &tmp.path().join("blank.png")).unwrap();
    spec.title = "Title Text".into();
    let titled = line_plot(&series, &spec, None, &tmp.path().join("titled.png")).unwrap();
    let (a, b) = (png_ink(&blank).0, png_ink(&titled).0);
    let differing: Vec<(u32, u32)> = a
        .enumerate_pixels()
        .filter(|(x, y, p)| b.get_pixel(*x, *y) != *p)
        .map(|(x, y, _)| (x, y))
        .collect();
    assert!(differing.len() > 150, "{} title pixels", differing.len());
    assert!(
        differing.iter().all(|&(_, y)| y < 50),
        "the title stays at the top"
    );
}

#[test]
fn runs_group_by_everything_but_the_seed() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path();
    write_run(p, "smal", 0, 0.0, &STEPS, |s| s as f64);
    write_run(p, "smal", 1, 0.0, &STEPS, |s| s as f64);
    write_run(&p.join("l"), "smal", 0, 0.01, &STEPS, |s| s as f64);
    write_run(p, "trpo", 3, 0.0, &STEPS, |s| s as f64);
    let groups = group_by_seed(find_runs(&[p.to_path_buf()]).unwrap());
    let labels: Vec<(&str, Vec<u64>)> = groups
        .iter()
        .map(|g| (g.label.as_str(), g.seeds()))
        .collect();
    assert_eq!(
        labels,
        vec![
            ("waterworld · smal lambda=0.01 (1 seed)", vec![0]),
            ("waterworld · smal lambda=0.0 (2 seeds)", vec![0, 1]),
            ("waterworld · trpo (1 seed)", vec![3]),
        ]
    );
    assert_eq!(
        groups[0].differs,
        vec![("smal.lambda".to_string(), "0.01".to_string())]
    );
    // a run given twice (as a folder and as a file in it) is one run
    let dir = p.join("waterworld__trpo__3__1");
    let twice = find_runs(&[dir.clone(), dir.join("episodes.csv")]).unwrap();
    assert_eq!(twice.len(), 1);
}

#[test]
fn a_missing_column_names_the_column_and_the_files() {
    let tmp = tempfile::tempdir().unwrap();
    let groups = group_by_seed(find_runs(&[two_seeds(tmp.path())]).unwrap());
    let err =
        learning_curves(&groups, &metric("reward/nope"), &CurveOptions::default()).unwrap_err();
    assert!(matches!(err, PlotError::MissingColumn { .. }), "{err:?}");
    let msg = err.to_string();
    for needle in [
        "\"reward/nope\"",
        "episodes.csv",
        "updates.csv",
        "reward/food",
        "entropy",
    ] {
        assert!(msg.contains(needle), "{needle:?} not in: {msg}");
    }
    // pinned to one file, the message names that file only
    let msg = learning_curves(
        &groups,
        &metric("episodes:entropy"),
        &CurveOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        msg.contains("episodes.csv") && !msg.contains("updates.csv"),
        "{msg}"
    );
    // a bad x column too
    let opts = CurveOptions {
        x: "wallclock".into(),
        ..CurveOptions::default()
    };
    let msg = learning_curves(&groups, &metric("team_return"), &opts)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("\"wallclock\"") && msg.contains("episodes.csv"),
        "{msg}"
    );
}

#[test]
fn metrics_come_from_either_file() {
    let tmp = tempfile::tempdir().unwrap();
    let groups = group_by_seed(find_runs(&[two_seeds(tmp.path())]).unwrap());
    let opts = CurveOptions::default();
    let y = |m: &str| {
        learning_curves(&groups, &metric(m), &opts).unwrap().0[0]
            .y
            .clone()
    };
    // entropy is only in updates.csv; edges is in both, episodes.csv first
    assert_eq!(y("entropy")[0], -0.05);
    assert_eq!(y("edges"), vec![11.5; 6]);
    assert_eq!(y("episodes:edges"), vec![11.5; 6]);
    assert_eq!(y("updates:edges"), vec![3.0; 6]);
    assert_eq!(y("reward/food")[5], 3.0);
    assert_eq!(metric("updates:edges").source, Source::Updates);
    assert_eq!(metric("reward/food").file_stem(), "reward_food");
    assert_eq!(metric("updates:edges").file_stem(), "updates_edges");
    let (_, spec) = learning_curves(&groups, &metric("entropy"), &opts).unwrap();
    assert_eq!(spec.y_label, "entropy (nats)");
}

#[test]
fn smoothing_resampling_and_bands() {
    assert_eq!(smooth(&[1.0, 2.0, 3.0, 4.0], 2), vec![1.0, 1.5, 2.5, 3.5]);
    assert_eq!(smooth(&[1.0, 2.0], 1), vec![1.0, 2.0]);
    assert_eq!(smooth(&[3.0, 6.0, 9.0], 10), vec![3.0, 4.5, 6.0]);
    let r = resample(
        &[0.0, 10.0, 20.0],
        &[0.0, 1.0, 3.0],
        &[-1.0, 0.0, 5.0, 10.0, 15.0, 20.0, 21.0],
    );
    assert!(r[0].is_nan() && r[6].is_nan());
    assert_eq!(&r[1..6], &[0.0, 0.5, 1.0, 2.0, 3.0]);

    // runs logged at different steps: an even grid over the steps all of them cover
    let a = (vec![0.0, 100.0, 200.0, 300.0], vec![0.0; 4]);
    let b = (vec![50.0, 150.0, 250.0], vec![0.0; 3]);
    let g = common_grid(&[a.clone(), b.clone()], 5);
    assert_eq!(g, vec![50.0, 100.0, 150.0, 200.0, 250.0]);
    let same = common_grid(&[a.clone(), (vec![0.0, 100.0, 200.0], vec![0.0; 3])], 7);
    assert_eq!(
        same,
        vec![0.0, 100.0, 200.0],
        "shared steps are kept as they are"
    );

    // std band and smoothing through the whole path
    let tmp = tempfile::tempdir().unwrap();
    let groups = group_by_seed(find_runs(&[two_seeds(tmp.path())]).unwrap());
    let opts = CurveOptions {
        band: Band::Std,
        smooth: 2,
        ..CurveOptions::default()
    };
    let (series, spec) = learning_curves(&groups, &metric("team_return"), &opts).unwrap();
    let s = &series[0];
    let (lo, hi) = s.band.as_ref().unwrap();
    // seed 0: 5, 10, 15, …  smoothed over 2: 5, 7.5, 12.5, …; seed 1 the same + 2
    assert_eq!(&s.y[..3], &[6.0, 8.5, 13.5]);
    assert_eq!(
        (lo[1], hi[1]),
        (7.5, 9.5),
        "population std of two values 1 apart from the mean"
    );
    let note = spec.note.unwrap();
    assert!(
        note.contains("mean ± 1 std") && note.contains("trailing mean over 2 rows"),
        "{note}"
    );
}

#[test]
fn csv_files_are_read_by_column_name_with_clear_errors() {
    let p = Path::new("/x/episodes.csv");
    let t = Table::parse(p, "step,task/goal,edges\n1,2.5,3\n2,,4\n3,1").unwrap();
    assert_eq!(t.rows(), 2, "an unfinished last line is left out");
    assert_eq!(t.column("task/goal").unwrap()[0], 2.5);
    assert!(
        t.column("task/goal").unwrap()[1].is_nan(),
        "an empty field is a gap"
    );
    let e = Table::parse(p, "a,b\n1,2\n3\n4,5\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("/x/episodes.csv") && e.contains("line 3"), "{e}");
    let t = Table::parse(p, "a,b\n1,x\n").unwrap();
    let e = t.column("b").unwrap_err().to_string();
    assert!(
        e.contains("line 2") && e.contains("\"b\" is not a number"),
        "{e}"
    );
}

#[test]
fn finding_runs_fails_clearly() {
    let tmp = tempfile::tempdir().unwrap();
    let e = find_runs(&[tmp.path().to_path_buf()])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no run directory") && e.contains(&tmp.path().display().to_string()),
        "{e}"
    );
    let missing = tmp.path().join("nope");
    let e = find_runs(std::slice::from_ref(&missing))
        .unwrap_err()
        .to_string();
    assert!(e.contains(&missing.display().to_string()), "{e}");
    // a config without [run]
    let d = tmp.path().join("r");
    std::fs::create_dir(&d).unwrap();
    std::fs::write(d.join("config.toml"), "[smal]\nlambda = 0.0\n").unwrap();
    std::fs::write(d.join("episodes.csv"), "episode,step\n").unwrap();
    let e = find_runs(std::slice::from_ref(&d)).unwrap_err().to_string();
    assert!(e.contains("config.toml") && e.contains("[run]"), "{e}");
}

/// Checks a chart's PNG and SVG: SVG holds every needle, PNG has drawn pixels.
fn check_both(png: &Path, svg: &Path, needles: &[&str]) {
    let text = std::fs::read_to_string(svg).unwrap();
    for n in needles {
        assert!(text.contains(n), "{n:?} not in {}", svg.display());
    }
    let (_, ink) = png_ink(png);
    assert!(ink > 5000, "{}: {ink} drawn pixels", png.display());
}

#[test]
fn bar_plot_draws_grouped_bars_with_error_bars() {
    let tmp = tempfile::tempdir().unwrap();
    let envs: Vec<String> = ["waterworld", "multiant"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let series = vec![
        BarSeries {
            label: "SMAL".into(),
            values: vec![1.0, 1.0],
            intervals: Some(vec![(0.9, 1.1), (0.8, 1.2)]),
        },
        BarSeries {
            label: "MADDPG".into(),
            values: vec![0.5, f64::NAN],
            intervals: None,
        },
    ];
    let mut spec = PlotSpec::new("Return relative to SMAL", "env", "return / SMAL's return");
    spec.reference_y = Some(1.0);
    let files: Vec<PathBuf> = ["png", "svg"]
        .iter()
        .map(|e| bar_plot(&envs, &series, &spec, &tmp.path().join(format!("b.{e}"))).unwrap())
        .collect();
    check_both(
        &files[0],
        &files[1],
        &["waterworld", "multiant", "SMAL", "MADDPG", "return / SMAL"],
    );

    let short = vec![BarSeries {
        label: "x".into(),
        values: vec![1.0],
        intervals: None,
    }];
    let e = bar_plot(&envs, &short, &spec, &tmp.path().join("c.png")).unwrap_err();
    assert!(e.to_string().contains("1 values for 2 categories"), "{e}");
    let e = bar_plot(&envs, &series, &spec, &tmp.path().join("c.jpg")).unwrap_err();
    assert!(matches!(e, PlotError::Format { .. }), "{e:?}");
}

#[test]
fn scatter_plot_draws_points_with_error_bars_and_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let series = vec![ScatterSeries {
        label: "waterworld".into(),
        connect: true,
        points: [0.0, 0.01, 0.1]
            .iter()
            .enumerate()
            .map(|(k, l)| ScatterPoint {
                x: 10.0 - 3.0 * k as f64,
                y: 20.0 + k as f64,
                x_interval: Some((9.0 - 3.0 * k as f64, 11.0 - 3.0 * k as f64)),
                y_interval: Some((19.0 + k as f64, 21.0 + k as f64)),
                label: Some(format!("λ={l}")),
            })
            .collect(),
    }];
    let spec = PlotSpec::new("Edges against return", "edges (count)", "team return");
    let files: Vec<PathBuf> = ["png", "svg"]
        .iter()
        .map(|e| scatter_plot(&series, &spec, &tmp.path().join(format!("s.{e}"))).unwrap())
        .collect();
    check_both(
        &files[0],
        &files[1],
        &["λ=0.01", "waterworld", "edges (count)"],
    );
    let none: Vec<ScatterSeries> = vec![];
    assert!(scatter_plot(&none, &spec, &tmp.path().join("n.png")).is_err());
}

#[test]
fn graph_plot_draws_panels_of_nodes_and_weighted_edges() {
    let tmp = tempfile::tempdir().unwrap();
    let nodes = |xy: Vec<(f64, f64)>| -> Vec<Node> {
        xy.into_iter()
            .enumerate()
            .map(|(k, (x, y))| Node {
                label: format!("{k}"),
                x,
                y,
                group: k,
            })
            .collect()
    };
    let panels = vec![
        GraphPanel {
            title: "positions, t = 0".into(),
            nodes: nodes(vec![(0.1, 0.2), (0.8, 0.9), (0.5, 0.5)]),
            edges: vec![],
        },
        GraphPanel {
            title: "graph, t = 0".into(),
            nodes: nodes(circle_layout(3)),
            edges: vec![
                Edge {
                    from: 0,
                    to: 1,
                    weight: 1.0,
                },
                Edge {
                    from: 1,
                    to: 2,
                    weight: 0.2,
                },
                Edge {
                    from: 0,
                    to: 2,
                    weight: 0.0,
                },
            ],
        },
    ];
    let mut spec = PlotSpec::new("One episode", "", "");
    spec.width = 800;
    spec.height = suggested_height(800, 2, 2);
    let files: Vec<PathBuf> = ["png", "svg"]
        .iter()
        .map(|e| graph_plot(&panels, 2, &spec, &tmp.path().join(format!("g.{e}"))).unwrap())
        .collect();
    check_both(
        &files[0],
        &files[1],
        &["positions, t = 0", "graph, t = 0", "One episode", ">\n2\n<"],
    );
    let (img, _) = png_ink(&files[0]);
    assert_eq!(img.dimensions(), (800, spec.height));

    let mut bad = panels.clone();
    bad[1].edges.push(Edge {
        from: 0,
        to: 3,
        weight: 1.0,
    });
    let e = graph_plot(&bad, 2, &spec, &tmp.path().join("bad.png")).unwrap_err();
    assert!(e.to_string().contains("edge 0 - 3 but 3 nodes"), "{e}");
    let mut bad = panels;
    bad[0].edges.push(Edge {
        from: 0,
        to: 1,
        weight: -1.0,
    });
    assert!(graph_plot(&bad, 2, &spec, &tmp.path().join("bad.png")).is_err());
}
