//! `smal reproduce all --budget smoke`: every experiment's sweeps train, and every table and
//! figure file is written, non-empty, with the rows of the paper's layout.

use std::path::Path;
use std::process::Command;

fn nonempty(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(!bytes.is_empty(), "{} is empty", path.display());
    String::from_utf8_lossy(&bytes).into_owned()
}

fn table_rows(md: &str) -> usize {
    md.lines()
        .filter(|l| l.starts_with('|') && !l.starts_with("|---"))
        .count()
        - 1
}

#[test]
fn reproduce_all_smoke_writes_every_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("repro");
    let status = Command::new(env!("CARGO_BIN_EXE_smal"))
        .args([
            "reproduce",
            "all",
            "--budget",
            "smoke",
            "--jobs",
            "2",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&status.stderr);
    assert!(status.status.success(), "{log}");
    // runs that experiments share are trained once: per seed Table 2's learned graph (3 envs),
    // Figure 3's SMAL, Figure 4's Waterworld (Figure 3's five) and its two MuJoCo SMAL bars,
    // Figure 5's λ = 0 (3 envs); Figure 6 is Figure 5's λ = 1 on Waterworld, seed 0
    let reused = log
        .lines()
        .filter(|l| l.contains(": the same run as "))
        .count();
    assert_eq!(reused, 2 * 14 + 1, "{log}");
    let run = |exp: &str, name: &str| {
        std::fs::read(
            out.join(exp)
                .join("waterworld")
                .join(name)
                .join("episodes.csv"),
        )
        .unwrap()
    };
    assert_eq!(
        run("table2", "waterworld__smal__graph=learned__seed=1"),
        run(
            "table1",
            "waterworld__smal__share_messages=true__share_rewards=true__seed=1"
        )
    );

    let t1 = nonempty(&out.join("table1/table1.md"));
    assert_eq!(table_rows(&t1), 4, "{t1}");
    assert!(t1.contains("| ✓ | ✓ |") && t1.contains("812.45"));
    assert!(
        t1.lines()
            .filter(|l| l.starts_with('|'))
            .all(|l| !l.contains('—')),
        "a Table 1 cell has no finished run:\n{t1}"
    );
    assert_eq!(
        nonempty(&out.join("table1/table1.csv")).lines().count(),
        1 + 4 * 3
    );
    let t2 = nonempty(&out.join("table2/table2.md"));
    assert_eq!(table_rows(&t2), 2, "{t2}");
    assert!(t2.contains("| Graph |") && t2.contains("| Mean |") && t2.contains("636.92"));
    assert_eq!(
        nonempty(&out.join("table2/table2.csv")).lines().count(),
        1 + 2 * 3
    );

    let f4 = nonempty(&out.join("fig4/fig4.csv"));
    assert_eq!(f4.lines().count(), 1 + 3 * 5);
    assert!(
        f4.lines().skip(1).all(|l| l.split(',').nth(2) == Some("2")),
        "{f4}"
    );
    assert_eq!(
        nonempty(&out.join("fig4/random.csv")).lines().count(),
        1 + 3
    );
    let f5 = nonempty(&out.join("fig5/fig5.csv"));
    assert_eq!(f5.lines().count(), 1 + 3 * 10);
    let trace = nonempty(&out.join("fig6/trace.csv"));
    assert!(trace.starts_with("t,agent,x,y,w0,w1,w2,w3\n"));
    assert_eq!((trace.lines().count() - 1) % 4, 0);
    for f in [
        "fig3/fig3",
        "fig4/fig4",
        "fig5/fig5_waterworld",
        "fig5/fig5_multiwalker",
        "fig5/fig5_multiant",
        "fig6/fig6",
    ] {
        for ext in ["png", "svg"] {
            nonempty(&out.join(format!("{f}.{ext}")));
        }
    }
    let readme = nonempty(&out.join("README.md"));
    for needle in [
        "command: ",
        "date: ",
        "machine: ",
        "git commit: ",
        "`fig6/fig6.png`",
    ] {
        assert!(readme.contains(needle), "{readme}");
    }

    // a second run trains nothing and rebuilds the same tables
    let again = Command::new(env!("CARGO_BIN_EXE_smal"))
        .args([
            "reproduce",
            "table1",
            "--budget",
            "smoke",
            "--report-only",
            "--out",
        ])
        .arg(&out)
        .status()
        .unwrap();
    assert!(again.success());
    assert_eq!(nonempty(&out.join("table1/table1.md")), t1);
}
