//! Optimisers against hand-worked numbers, checkpoints, error reporting, a small regression,
//! and (further down) the TRPO helpers and the graph encoders' permutation invariance.

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use smal::nn::checkpoint::{self, CheckpointMeta, RngState};
use smal::nn::optim::{
    clip_grad_norm, clip_grad_norm_joint, clip_grad_norm_per_tensor, clip_scales,
};
use smal::nn::{init, Activation, Adam, Mlp, MlpCache, NnError, ParamStore, RmsProp};

fn close(a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() <= tol, "{a:.17} vs {b:.17}");
}

// one scalar parameter p0 = 1 with the given gradients, through `step`
fn scalar_run(grads: &[f64], mut step: impl FnMut(&mut ParamStore<f64>)) -> Vec<f64> {
    let mut store = ParamStore::new();
    let id = store.add("p", DMatrix::from_element(1, 1, 1.0)).unwrap();
    grads
        .iter()
        .map(|&g| {
            store.zero_grad();
            store.grad_mut(id)[(0, 0)] = g;
            step(&mut store);
            store.value(id)[(0, 0)]
        })
        .collect()
}

#[test]
fn adam_matches_hand_computed_steps() {
    // lr 0.1, β1 0.9, β2 0.999, ε 1e-8, p0 = 1, gradients 0.5 then −0.25.
    // step 1: m = 0.1·0.5 = 0.05, v = 0.001·0.25 = 0.00025,
    //         m̂ = 0.05/0.1 = 0.5, v̂ = 0.00025/0.001 = 0.25, √v̂ = 0.5,
    //         p = 1 − 0.1·0.5/(0.5 + 1e-8) = 1 − 0.09999999800 = 0.900000002
    // step 2: m = 0.9·0.05 + 0.1·(−0.25) = 0.02, v = 0.999·0.00025 + 0.001·0.0625 = 0.00031225,
    //         m̂ = 0.02/0.19 = 0.1052631579, v̂ = 0.00031225/0.001999 = 0.1562031016,
    //         √v̂ = 0.3952253806, p = 0.900000002 − 0.1·0.1052631579/0.3952253906 = 0.8733662987
    let mut adam = Adam::with(0.1, 0.9, 0.999, 1e-8);
    let ps = scalar_run(&[0.5, -0.25], |s| adam.step(s).unwrap());
    close(ps[0], 0.900000002, 1e-12);
    close(ps[1], 0.8733662987, 1e-10);
    close(adam.m[0][(0, 0)], 0.02, 1e-15);
    close(adam.v[0][(0, 0)], 0.00031225, 1e-15);
    assert_eq!(adam.t, 2);
}

#[test]
fn rmsprop_matches_hand_computed_steps() {
    // lr 0.01, α 0.99, ε 1e-8, p0 = 1, gradients 0.5 then −0.25.
    // step 1: v = 0.01·0.25 = 0.0025, √v = 0.05, p = 1 − 0.01·0.5/(0.05 + 1e-8) = 0.90000002
    // step 2: v = 0.99·0.0025 + 0.01·0.0625 = 0.0031, √v = 0.05567764363,
    //         p = 0.90000002 + 0.01·0.25/0.05567765363 = 0.90000002 + 0.04490131744 = 0.9449013374
    let mut rms = RmsProp::with(0.01, 0.99, 1e-8);
    let ps = scalar_run(&[0.5, -0.25], |s| rms.step(s).unwrap());
    close(ps[0], 0.90000002, 1e-12);
    close(ps[1], 0.9449013374, 1e-10);
    close(rms.v[0][(0, 0)], 0.0031, 1e-15);
}

#[test]
fn clipping_by_global_norm_and_per_tensor() {
    let mut store = ParamStore::<f64>::new();
    let a = store.add("a", DMatrix::zeros(1, 2)).unwrap();
    let b = store.add("b", DMatrix::zeros(1, 1)).unwrap();
    // gradients (3, 4) and (12): global norm 13
    store.grad_mut(a).copy_from_slice(&[3.0, 4.0]);
    store.grad_mut(b)[(0, 0)] = 12.0;
    let norm = clip_grad_norm(&mut store, 1.3).unwrap();
    close(norm, 13.0, 1e-12);
    close(store.grad_norm(), 1.3, 1e-6);
    close(store.grad(a)[(0, 0)], 0.3, 1e-6);
    // per tensor: (3, 4) has norm 5 → scaled to 1; (12) → 1
    store.grad_mut(a).copy_from_slice(&[3.0, 4.0]);
    store.grad_mut(b)[(0, 0)] = 12.0;
    let largest = clip_grad_norm_per_tensor(&mut store, 1.0).unwrap();
    close(largest, 12.0, 1e-12);
    close(store.grad(a).norm(), 1.0, 1e-6);
    close(store.grad(b)[(0, 0)], 1.0, 1e-6);
    assert!(clip_grad_norm(&mut store, 0.0).is_err());
    // jointly over two stores: (3, 4) here and (12) there, joint norm 13, one factor for both
    let mut other = ParamStore::<f64>::new();
    let c = other.add("c", DMatrix::zeros(1, 1)).unwrap();
    store.grad_mut(a).copy_from_slice(&[3.0, 4.0]);
    store.grad_mut(b)[(0, 0)] = 0.0;
    other.grad_mut(c)[(0, 0)] = 12.0;
    let norm = clip_grad_norm_joint(&mut [&mut store, &mut other], 1.3).unwrap();
    close(norm, 13.0, 1e-12);
    close(store.grad(a)[(0, 1)], 0.4, 1e-6);
    close(other.grad(c)[(0, 0)], 1.2, 1e-6);
    // below the limit nothing changes
    let norm = clip_grad_norm_joint(&mut [&mut store, &mut other], 10.0).unwrap();
    close(norm, 1.3, 1e-6);
    close(other.grad(c)[(0, 0)], 1.2, 1e-6);
}

// a small trained model: MLP + Adam after a few steps, with its RNG
fn trained(seed: u64) -> (ParamStore<f32>, Mlp, Adam<f32>, ChaCha8Rng) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut store = ParamStore::new();
    let mlp = Mlp::new(
        &mut store,
        "pi",
        &[5, 8, 3],
        Activation::Tanh,
        Activation::Identity,
        &mut rng,
    )
    .unwrap();
    let mut adam = Adam::new(1e-2);
    let mut cache = MlpCache::default();
    for _ in 0..3 {
        let x: DMatrix<f32> = init::uniform(5, 6, -1.0, 1.0, &mut rng);
        store.zero_grad();
        let y = mlp.forward(&store, &x, &mut cache).unwrap().clone();
        mlp.backward(&mut store, &mut cache, &y).unwrap();
        adam.step(&mut store).unwrap();
    }
    (store, mlp, adam, rng)
}

fn meta(rng: &ChaCha8Rng) -> CheckpointMeta {
    CheckpointMeta {
        config: serde_json::json!({"env": "waterworld", "lr": 0.01}),
        step: 3,
        rng: Some(RngState::capture(rng)),
        optimizer: None,
    }
}

#[test]
fn checkpoint_round_trip_is_bit_identical_and_deterministic() {
    use rand::RngExt;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ckpt.safetensors");
    let (store, _, adam, rng) = trained(11);
    checkpoint::save(&path, &store, Some(&adam), &meta(&rng)).unwrap();
    // identical state gives identical bytes
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(
        bytes,
        checkpoint::to_bytes(&store, Some(&adam), &meta(&rng)).unwrap()
    );
    // exactly one metadata key, its JSON led by the checksum
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let info = header.metadata().as_ref().unwrap();
    let keys: Vec<_> = info.keys().cloned().collect();
    assert_eq!(keys, vec!["config".to_string()]);
    assert!(
        info["config"].starts_with(r#"{"crc32":""#),
        "{}",
        info["config"]
    );
    // a fresh model with other weights, restored
    let (mut other, _, _, _) = trained(99);
    let mut fresh = Adam::<f32>::new(1e-2);
    let m = checkpoint::load(&path, &mut other, Some(&mut fresh)).unwrap();
    assert_eq!(m.step, 3);
    assert_eq!(m.optimizer.as_deref(), Some("adam"));
    for id in store.ids() {
        let (a, b) = (store.value(id).as_slice(), other.value(id).as_slice());
        assert!(
            a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()),
            "{}",
            store.name(id)
        );
    }
    assert_eq!(fresh.t, adam.t);
    for (a, b) in adam
        .m
        .iter()
        .chain(&adam.v)
        .zip(fresh.m.iter().chain(&fresh.v))
    {
        assert!(a
            .iter()
            .zip(b.iter())
            .all(|(x, y)| x.to_bits() == y.to_bits()));
    }
    // the RNG continues exactly
    let mut r1 = rng.clone();
    let mut r2 = m.rng.unwrap().restore().unwrap();
    assert_eq!(r1.random::<u64>(), r2.random::<u64>());
    // and the next optimiser steps agree bit for bit
    let (mut s1, mut s2) = (store.clone(), other.clone());
    let (mut a1, mut a2) = (adam.clone(), fresh);
    for id in s1.ids().collect::<Vec<_>>() {
        s1.grad_mut(id).fill(0.5);
        s2.grad_mut(id).fill(0.5);
    }
    a1.step(&mut s1).unwrap();
    a2.step(&mut s2).unwrap();
    for id in s1.ids() {
        assert_eq!(s1.value(id), s2.value(id));
    }
}

#[test]
fn truncated_corrupted_and_foreign_checkpoints_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let (store, _, adam, rng) = trained(12);
    let bytes = checkpoint::to_bytes(&store, Some(&adam), &meta(&rng)).unwrap();
    let (mut target, _, _, _) = trained(13);
    let mut opt = Adam::<f32>::new(1e-2);
    let load = |data: &[u8], target: &mut ParamStore<f32>, opt: &mut Adam<f32>| {
        let p = dir.path().join("bad.safetensors");
        std::fs::write(&p, data).unwrap();
        checkpoint::load(&p, target, Some(opt))
    };
    // truncations at many points
    for cut in [0, 4, 8, 20, bytes.len() / 2, bytes.len() - 1] {
        let e = load(&bytes[..cut], &mut target, &mut opt).unwrap_err();
        assert!(matches!(e, NnError::Checkpoint { .. }), "cut {cut}: {e}");
    }
    // a flipped header byte and random garbage
    let mut bad = bytes.clone();
    bad[10] ^= 0xff;
    assert!(load(&bad, &mut target, &mut opt).is_err());
    // one flipped bit anywhere in the tensors' data (the last byte, the first data byte) or in
    // a value of the metadata JSON is caught by the checksum, before anything is written
    let n = 8 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let text = std::str::from_utf8(&bytes[8..n]).unwrap();
    let step_at = 8 + text.find(r#"\"step\":3"#).unwrap() + r#"\"step\":"#.len();
    for at in [bytes.len() - 1, n, step_at] {
        let mut bad = bytes.clone();
        bad[at] ^= 0x01;
        let before = target.clone();
        let p = dir.path().join("flipped.safetensors");
        std::fs::write(&p, &bad).unwrap();
        let e = checkpoint::verify(&p).unwrap_err().to_string();
        assert!(
            e.contains("flipped.safetensors") && e.contains("CRC-32"),
            "byte {at}: {e}"
        );
        let e = load(&bad, &mut target, &mut opt).unwrap_err().to_string();
        assert!(e.contains("CRC-32"), "byte {at}: {e}");
        assert!(target.ids().all(|id| target.value(id) == before.value(id)));
    }
    // a file written before the checksum (only "config") still loads
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let stored = &header.metadata().as_ref().unwrap()["config"];
    // {"crc32":"01234567", taken out
    let json = format!("{{{}", &stored[r#"{"crc32":"01234567","#.len()..]);
    assert!(json.starts_with(r#"{"config":"#), "{json}");
    let info = std::collections::HashMap::from([("config".to_string(), json)]);
    let old = safetensors::serialize(st.tensors(), Some(info)).unwrap();
    let m = load(&old, &mut target, &mut opt).unwrap();
    assert_eq!(m.step, 3);
    for id in store.ids() {
        assert_eq!(store.value(id), target.value(id), "{}", store.name(id));
    }
    // and one key more is refused, naming the keys
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut info = header.metadata().clone().unwrap();
    info.insert("extra".into(), "1".into());
    let extra = safetensors::serialize(st.tensors(), Some(info)).unwrap();
    let e = load(&extra, &mut target, &mut opt).unwrap_err().to_string();
    assert!(e.contains("extra"), "{e}");
    let garbage: Vec<u8> = (0..500u32).map(|i| (i * 37 % 251) as u8).collect();
    assert!(load(&garbage, &mut target, &mut opt).is_err());
    // a valid safetensors file that is not ours (no metadata)
    let data = vec![0u8; 8];
    let view =
        safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![2], &data).unwrap();
    let foreign = safetensors::serialize(vec![("w", view)], None).unwrap();
    let e = load(&foreign, &mut target, &mut opt).unwrap_err();
    assert!(matches!(e, NnError::Checkpoint { .. }), "{e}");
    // a missing file
    let e = checkpoint::load(&dir.path().join("none"), &mut target, None).unwrap_err();
    assert!(matches!(e, NnError::Checkpoint { .. }));
}

#[test]
fn load_names_the_tensor_whose_shape_or_name_differs() {
    let (store, _, _, rng) = trained(14);
    let bytes = checkpoint::to_bytes(&store, None, &meta(&rng)).unwrap();
    let p = std::path::Path::new("mem");
    // a model whose second layer is wider
    let mut g = ChaCha8Rng::seed_from_u64(0);
    let mut wide = ParamStore::<f32>::new();
    Mlp::new(
        &mut wide,
        "pi",
        &[5, 9, 3],
        Activation::Tanh,
        Activation::Identity,
        &mut g,
    )
    .unwrap();
    let before = wide.clone();
    match checkpoint::from_bytes(&bytes, p, &mut wide, None).unwrap_err() {
        NnError::TensorMismatch {
            name,
            expected,
            got,
        } => {
            assert_eq!(name, "param.pi.l0.weight");
            assert!(
                expected.contains("[9, 5]") && got.contains("[8, 5]"),
                "{expected} / {got}"
            );
        }
        e => panic!("{e}"),
    }
    // nothing was written on failure
    for id in wide.ids() {
        assert_eq!(wide.value(id), before.value(id));
    }
    // a model with a differently named network
    let mut renamed = ParamStore::<f32>::new();
    Mlp::new(
        &mut renamed,
        "vf",
        &[5, 8, 3],
        Activation::Tanh,
        Activation::Identity,
        &mut g,
    )
    .unwrap();
    let e = checkpoint::from_bytes(&bytes, p, &mut renamed, None).unwrap_err();
    assert!(
        matches!(&e, NnError::TensorMismatch { name, got, .. } if name == "param.vf.l0.weight" && got == "absent"),
        "{e}"
    );
    // a model missing a tensor the file has
    let mut fewer = ParamStore::<f32>::new();
    Mlp::new(
        &mut fewer,
        "pi",
        &[5, 8],
        Activation::Tanh,
        Activation::Identity,
        &mut g,
    )
    .unwrap();
    let e = checkpoint::from_bytes(&bytes, p, &mut fewer, None).unwrap_err();
    assert!(
        matches!(&e, NnError::TensorMismatch { name, expected, .. } if name == "param.pi.l1.bias" && expected == "absent"),
        "{e}"
    );
    // f64 model reading an f32 file
    let mut f64store = ParamStore::<f64>::new();
    Mlp::new(
        &mut f64store,
        "pi",
        &[5, 8, 3],
        Activation::Tanh,
        Activation::Identity,
        &mut g,
    )
    .unwrap();
    let e = checkpoint::from_bytes(&bytes, p, &mut f64store, None).unwrap_err();
    assert!(
        e.to_string().contains("F64") && e.to_string().contains("F32"),
        "{e}"
    );
}

#[test]
fn forward_shape_mismatch_names_both_shapes_and_the_layer() {
    let mut g = ChaCha8Rng::seed_from_u64(1);
    let mut store = ParamStore::<f32>::new();
    let mlp = Mlp::new(
        &mut store,
        "policy",
        &[4, 6, 2],
        Activation::Relu,
        Activation::Identity,
        &mut g,
    )
    .unwrap();
    let x = DMatrix::<f32>::zeros(5, 3);
    let e = mlp
        .forward(&store, &x, &mut MlpCache::default())
        .unwrap_err();
    assert_eq!(
        e,
        NnError::ShapeMismatch {
            layer: "policy".into(),
            expected: vec![4, 3],
            got: vec![5, 3]
        }
    );
    assert_eq!(e.to_string(), "policy: expected shape [4, 3], got [5, 3]");
    let mut cache = MlpCache::default();
    mlp.forward(&store, &DMatrix::zeros(4, 3), &mut cache)
        .unwrap();
    let e = mlp
        .backward(&mut store, &mut cache, &DMatrix::zeros(2, 4))
        .unwrap_err();
    assert!(
        e.to_string().contains("policy (output gradient)") && e.to_string().contains("[2, 3]"),
        "{e}"
    );
    let e = mlp.layers[1]
        .forward_into(&store, &DMatrix::zeros(7, 1), &mut DMatrix::zeros(0, 0))
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "policy.l1: expected shape [6, 1], got [7, 1]"
    );
}

#[test]
fn mlp_with_adam_fits_sin_on_minus_pi_to_pi() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut store = ParamStore::<f32>::new();
    let mlp = Mlp::new(
        &mut store,
        "sin",
        &[1, 32, 32, 1],
        Activation::Tanh,
        Activation::Identity,
        &mut rng,
    )
    .unwrap();
    let n = 128;
    let x = DMatrix::<f32>::from_fn(1, n, |_, j| {
        -std::f32::consts::PI + 2.0 * std::f32::consts::PI * j as f32 / (n - 1) as f32
    });
    let target = x.map(f32::sin);
    let mut adam = Adam::new(1e-2);
    let mut cache = MlpCache::default();
    let mut mse = f32::INFINITY;
    for _ in 0..1500 {
        store.zero_grad();
        let y = mlp.forward(&store, &x, &mut cache).unwrap();
        let diff = y - &target;
        mse = diff.norm_squared() / n as f32;
        let grad = diff * (2.0 / n as f32);
        mlp.backward(&mut store, &mut cache, &grad).unwrap();
        adam.step(&mut store).unwrap();
    }
    assert!(mse < 1e-3, "mse {mse}");
}

#[test]
fn graph_encoders_are_invariant_to_relabelling_nodes() {
    use smal::nn::graph::{mean_pool, ChebConv, GraphCache, MeanAggregation, SpectralConv};
    let mut g = ChaCha8Rng::seed_from_u64(30);
    let n = 6;
    let mut store = ParamStore::<f64>::new();
    let cheb1 = ChebConv::new(&mut store, "c1", 4, 8, 2, &mut g).unwrap();
    let cheb2 = ChebConv::new(&mut store, "c2", 8, 5, 2, &mut g).unwrap();
    let spec = SpectralConv::new(&mut store, "s", 4, 5, 3, &mut g).unwrap();
    let mean = MeanAggregation::new(&mut store, "m", 4, 5, &mut g).unwrap();
    let x: DMatrix<f64> = init::uniform(4, n, -1.0, 1.0, &mut g);
    let adj: DMatrix<f64> = init::uniform(n, n, 0.0, 1.0, &mut g);
    // ψ: 2-layer Chebyshev with ReLU, then mean over nodes; and the two alternatives
    let encode = |x: &DMatrix<f64>, a: &DMatrix<f64>| -> Vec<DMatrix<f64>> {
        let mut c = GraphCache::default();
        let h = cheb1
            .forward(&store, x, a, &mut c)
            .unwrap()
            .map(|v| v.max(0.0));
        let y = cheb2
            .forward(&store, &h, a, &mut c)
            .unwrap()
            .map(|v| v.max(0.0));
        let s = spec.forward(&store, x, a, &mut c).unwrap().clone();
        let m = mean.forward(&store, x, a, &mut c).unwrap().clone();
        vec![mean_pool(&y), mean_pool(&s), mean_pool(&m)]
    };
    let base = encode(&x, &adj);
    // relabel: node perm[i] of the new graph is node i of the old one
    let perm = [3usize, 0, 5, 1, 4, 2];
    let mut xp = x.clone();
    let mut ap = adj.clone();
    for i in 0..n {
        xp.set_column(perm[i], &x.column(i));
        for j in 0..n {
            ap[(perm[i], perm[j])] = adj[(i, j)];
        }
    }
    let relabelled = encode(&xp, &ap);
    for (k, (a, b)) in base.iter().zip(&relabelled).enumerate() {
        assert!((a - b).abs().max() < 1e-10, "encoder {k}: {a} vs {b}");
        assert!(a.abs().max() > 1e-3);
    }
    // and a different graph gives a different g (the test can fail)
    let other = encode(&x, &adj.map(|v| v * v));
    assert!((&base[0] - &other[0]).abs().max() > 1e-6);
}

#[test]
fn flat_vectors_round_trip_and_set_parameters() {
    use smal::nn::flat::{flat_params, set_flat_params, unflatten};
    let (mut store, _, _, _) = trained(50);
    let v = flat_params(&store);
    assert_eq!(v.len(), store.num_scalars());
    let doubled = &v * 2.0;
    set_flat_params(&mut store, &doubled).unwrap();
    assert_eq!(flat_params(&store), doubled);
    let parts = unflatten(&store, &v).unwrap();
    let first = store.ids().next().unwrap();
    assert_eq!(&parts[0] * 2.0, *store.value(first));
    assert!(set_flat_params(&mut store, &nalgebra::DVector::zeros(3)).is_err());
}

#[test]
fn conjugate_gradient_solves_a_random_spd_system() {
    let mut g = ChaCha8Rng::seed_from_u64(51);
    let n = 30;
    let m: DMatrix<f64> = init::normal(n, n, 1.0, &mut g);
    let a = m.transpose() * &m + DMatrix::identity(n, n) * 0.5;
    let b = nalgebra::DVector::from_fn(n, |i, _| (i as f64 * 0.37).sin());
    let res = smal::nn::flat::conjugate_gradient(|v| Ok(&a * v), &b, 200, 1e-12).unwrap();
    let resid = (&a * &res.x - &b).norm();
    assert!(
        resid < 1e-8,
        "residual {resid} after {} iterations",
        res.iterations
    );
    let direct = a.clone().lu().solve(&b).unwrap();
    assert!((&res.x - direct).abs().max() < 1e-8);
}

#[test]
fn fisher_vector_product_matches_finite_differences_of_the_kl_gradient() {
    use smal::nn::dist::{gaussian_kl, gaussian_kl_backward};
    use smal::nn::flat::{
        flat_grads, flat_params, gaussian_fisher_vector_product, set_flat_params,
    };
    use smal::nn::gradcheck::compare;
    let mut g = ChaCha8Rng::seed_from_u64(52);
    let mut store = ParamStore::<f64>::new();
    let mlp = Mlp::new(
        &mut store,
        "pi",
        &[4, 7, 2],
        Activation::Tanh,
        Activation::Identity,
        &mut g,
    )
    .unwrap();
    let log_std = store
        .add("pi.log_std", init::uniform(2, 1, -0.5, 0.2, &mut g))
        .unwrap();
    let x: DMatrix<f64> = init::uniform(4, 9, -1.0, 1.0, &mut g);
    let b = x.ncols();
    // the old policy, fixed
    let mut cache = MlpCache::default();
    let mu_old = mlp.forward(&store, &x, &mut cache).unwrap().clone();
    let ls_old = DMatrix::from_fn(2, b, |i, _| store.value(log_std)[(i, 0)]);
    // ∇θ of mean KL(old ‖ θ), analytic
    let kl_grad = |s: &ParamStore<f64>| -> nalgebra::DVector<f64> {
        let mut s = s.clone();
        s.zero_grad();
        let mut c = MlpCache::default();
        let mu = mlp.forward(&s, &x, &mut c).unwrap().clone();
        let ls = DMatrix::from_fn(2, b, |i, _| s.value(log_std)[(i, 0)]);
        let mut out = DMatrix::zeros(0, 0);
        gaussian_kl(&mu_old, &ls_old, &mu, &ls, &mut out).unwrap();
        let mut grads: [DMatrix<f64>; 4] = Default::default();
        gaussian_kl_backward(
            &mu_old,
            &ls_old,
            &mu,
            &ls,
            &DMatrix::from_element(1, b, 1.0 / b as f64),
            &mut grads,
        )
        .unwrap();
        mlp.backward(&mut s, &mut c, &grads[2]).unwrap();
        let dls = grads[3].column_sum();
        for i in 0..2 {
            s.grad_mut(log_std)[(i, 0)] = dls[i];
        }
        flat_grads(&s)
    };
    let theta = flat_params(&store);
    let v = nalgebra::DVector::from_fn(theta.len(), |i, _| ((i * 7 % 11) as f64 - 5.0) / 5.0);
    let fv = gaussian_fisher_vector_product(&mlp, log_std, &store, &x, &v, 0.0).unwrap();
    // Hessian of the KL at θ_old is the Fisher: central differences of its gradient along v
    let h = 1e-5;
    let mut s = store.clone();
    set_flat_params(&mut s, &(&theta + &v * h)).unwrap();
    let gp = kl_grad(&s);
    set_flat_params(&mut s, &(&theta - &v * h)).unwrap();
    let gm = kl_grad(&s);
    let numeric = (gp - gm) / (2.0 * h);
    compare(
        "fisher-vector product",
        fv.as_slice(),
        numeric.as_slice(),
        1e-6,
    )
    .unwrap();
    // damping adds λ v
    let fvd = gaussian_fisher_vector_product(&mlp, log_std, &store, &x, &v, 0.1).unwrap();
    assert!((fvd - &fv - &v * 0.1).abs().max() < 1e-14);
}

#[test]
fn orthogonal_init_gives_orthonormal_rows_or_columns_and_default_init_is_bounded() {
    let mut g = ChaCha8Rng::seed_from_u64(60);
    for (r, c) in [(6, 4), (4, 6), (5, 5)] {
        let w: DMatrix<f64> = init::orthogonal(r, c, 2.0, &mut g);
        let gram = if r >= c {
            w.transpose() * &w
        } else {
            &w * w.transpose()
        };
        let k = r.min(c);
        assert!((gram - DMatrix::identity(k, k) * 4.0).abs().max() < 1e-12);
    }
    let mut store = ParamStore::<f64>::new();
    let mlp = Mlp::new_orthogonal(
        &mut store,
        "o",
        &[8, 16, 2],
        Activation::Tanh,
        Activation::Identity,
        (2f64.sqrt(), 0.01),
        &mut g,
    )
    .unwrap();
    let w1 = store.value(mlp.layers[1].weight);
    assert!(
        (w1 * w1.transpose() - DMatrix::identity(2, 2) * 1e-4)
            .abs()
            .max()
            < 1e-15
    );
    assert!(store.value(mlp.layers[0].bias).iter().all(|&b| b == 0.0));
    let mut store = ParamStore::<f64>::new();
    let lin = smal::nn::Linear::new(&mut store, "l", 25, 40, &mut g).unwrap();
    let w = store.value(lin.weight);
    assert!(
        w.iter().all(|v| v.abs() < 0.2) && w.abs().max() > 0.15,
        "U(−1/5, 1/5)"
    );
}

#[test]
fn predict_equals_forward_and_refuses_backward() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut store = ParamStore::<f32>::new();
    let mlp = Mlp::new(
        &mut store,
        "q",
        &[9, 16, 16, 2],
        Activation::Relu,
        Activation::Identity,
        &mut rng,
    )
    .unwrap();
    let x: DMatrix<f32> = init::uniform(9, 7, -1.0, 1.0, &mut rng);
    let (mut a, mut b) = (MlpCache::default(), MlpCache::default());
    let y = mlp.forward(&store, &x, &mut a).unwrap().clone();
    let p = mlp.predict(&store, &x, &mut b).unwrap().clone();
    assert!(y
        .iter()
        .zip(p.iter())
        .all(|(u, v)| u.to_bits() == v.to_bits()));
    let err = mlp
        .backward(&mut store, &mut b, &DMatrix::zeros(2, 7))
        .unwrap_err();
    assert!(err.to_string().contains("predict"), "{err}");
}

#[test]
fn backward_params_gives_the_parameter_gradients_of_backward() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut store = ParamStore::<f32>::new();
    let mlp = Mlp::new(
        &mut store,
        "q",
        &[9, 16, 16, 3],
        Activation::Relu,
        Activation::Tanh,
        &mut rng,
    )
    .unwrap();
    let x: DMatrix<f32> = init::uniform(9, 7, -1.0, 1.0, &mut rng);
    let dout: DMatrix<f32> = init::uniform(3, 7, -1.0, 1.0, &mut rng);
    let grads = |s: &ParamStore<f32>| -> Vec<u32> {
        s.ids()
            .flat_map(|id| s.grad(id).iter().map(|v| v.to_bits()).collect::<Vec<_>>())
            .collect()
    };
    // the reference: full backward after forward
    let mut full = store.clone();
    let mut c = MlpCache::default();
    mlp.forward(&full, &x, &mut c).unwrap();
    mlp.backward(&mut full, &mut c, &dout).unwrap();
    // after forward, reading the cached input
    let mut a = store.clone();
    let mut ca = MlpCache::default();
    mlp.forward(&a, &x, &mut ca).unwrap();
    mlp.backward_params(&mut a, &mut ca, None, &dout).unwrap();
    // after predict, given the input
    let mut b = store.clone();
    let mut cb = MlpCache::default();
    mlp.predict(&b, &x, &mut cb).unwrap();
    mlp.backward_params(&mut b, &mut cb, Some(&x), &dout)
        .unwrap();
    assert!(grads(&full).iter().any(|&g| g != 0));
    assert_eq!(grads(&full), grads(&a));
    assert_eq!(grads(&full), grads(&b));
    // a predict pass without its input, a wrong input and a wrong output gradient are errors
    let err = mlp
        .backward_params(&mut b, &mut cb, None, &dout)
        .unwrap_err();
    assert!(err.to_string().contains("predict"), "{err}");
    let short: DMatrix<f32> = DMatrix::zeros(9, 6);
    assert!(mlp
        .backward_params(&mut b, &mut cb, Some(&short), &dout)
        .is_err());
    assert!(mlp
        .backward_params(&mut b, &mut cb, Some(&x), &DMatrix::zeros(2, 7))
        .is_err());
}

#[test]
fn fused_step_equals_clip_step_polyak_and_zero_one_after_the_other() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let mut store = ParamStore::<f32>::new();
    let mlp = Mlp::new(
        &mut store,
        "q",
        &[9, 16, 1],
        Activation::Relu,
        Activation::Identity,
        &mut rng,
    )
    .unwrap();
    let bits = |s: &ParamStore<f32>| -> Vec<u32> {
        s.ids()
            .flat_map(|id| {
                let (v, g) = (s.value(id), s.grad(id));
                v.iter()
                    .chain(g.iter())
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    for per_tensor in [false, true] {
        let (mut a, mut b) = (store.clone(), store.clone());
        let mut target_a: ParamStore<f32> = store.clone();
        for id in store.ids() {
            target_a.value_mut(id).add_scalar_mut(0.25);
        }
        let mut target_b = target_a.clone();
        let (mut adam_a, mut adam_b) = (Adam::<f32>::new(1e-2), Adam::<f32>::new(1e-2));
        for step in 0..4 {
            // large gradients, so clipping at 0.5 is active
            let x: DMatrix<f32> = init::uniform(9, 5, -3.0, 3.0, &mut rng);
            let dout: DMatrix<f32> = init::uniform(1, 5, -40.0, 40.0, &mut rng);
            for s in [&mut a, &mut b] {
                let mut c = MlpCache::default();
                mlp.forward(s, &x, &mut c).unwrap();
                mlp.backward(s, &mut c, &dout).unwrap();
            }
            // one after the other
            let norm = if per_tensor {
                clip_grad_norm_per_tensor(&mut a, 0.5).unwrap()
            } else {
                clip_grad_norm(&mut a, 0.5).unwrap()
            };
            assert!(norm > 0.5, "step {step}: clipping inactive ({norm})");
            adam_a.step(&mut a).unwrap();
            for id in a.ids() {
                let p = a.value(id).clone();
                let t = target_a.value_mut(id);
                for (t, &p) in t.iter_mut().zip(p.iter()) {
                    *t = 0.99 * *t + 0.01 * p;
                }
            }
            a.zero_grad();
            // fused
            let scales = clip_scales(&b, 0.5, per_tensor).unwrap();
            adam_b
                .step_fused(&mut b, &scales, &mut target_b, 0.01)
                .unwrap();
            assert_eq!(bits(&a), bits(&b), "per_tensor {per_tensor}, step {step}");
            assert_eq!(bits(&target_a), bits(&target_b), "targets, step {step}");
        }
    }
    // mismatched scales or targets are errors
    let mut adam = Adam::<f32>::new(1e-3);
    let mut other = ParamStore::<f32>::new();
    assert!(adam
        .step_fused(&mut store.clone(), &[1.0], &mut store.clone(), 0.01)
        .is_err());
    let ones = vec![1.0; store.len()];
    assert!(adam
        .step_fused(&mut store.clone(), &ones, &mut other, 0.01)
        .is_err());
}

#[test]
fn adam_flushes_moments_before_they_go_subnormal() {
    // a gradient that stops: v decays by β2 per step and would sink through f32's subnormal
    // range (slow arithmetic); the flush sets it to 0 first, and p stays put from then on
    let mut store = ParamStore::<f32>::new();
    let id = store.add("p", DMatrix::from_element(1, 1, 1.0)).unwrap();
    let mut adam = Adam::new(1e-3);
    store.grad_mut(id)[(0, 0)] = 1e-12;
    adam.step(&mut store).unwrap();
    store.zero_grad();
    for _ in 0..2000 {
        adam.step(&mut store).unwrap();
    }
    let state = smal::nn::optim::OptimizerState::state_tensors(&adam, &store);
    for (name, t) in state {
        let v = t[(0, 0)];
        assert!(v == 0.0 || v.is_normal(), "{name} = {v:e} is subnormal");
    }
    // a tiny gradient enters as zero
    store.grad_mut(id)[(0, 0)] = 1e-20;
    let before = store.value(id)[(0, 0)];
    adam.step(&mut store).unwrap();
    assert_eq!(store.value(id)[(0, 0)], before);
}
