//! Gradient checks against central finite differences, permutation invariance,
//! and the YAML errors of the `diversity:` section.

use proptest::prelude::*;
use qsd::diversity::{parse_str, Kernel, Matrix, Measure, MeasureKind, Norm, Problem};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

const NORMS: [Norm; 5] = [Norm::L1, Norm::L2, Norm::Linf, Norm::L2Squared, Norm::Rms];

/// Every measure and norm the config can produce.
fn all_kinds() -> Vec<MeasureKind> {
    let mut v: Vec<MeasureKind> = NORMS
        .iter()
        .map(|&norm| MeasureKind::MeanPairwise { norm })
        .collect();
    for norm in NORMS {
        v.push(MeasureKind::Dpp {
            kernel: Kernel::Laplacian {
                norm,
                bandwidth: 2.0,
            },
        });
    }
    v.push(MeasureKind::Dpp {
        kernel: Kernel::Rbf { bandwidth: 0.7 },
    });
    v
}

fn random_matrix(rng: &mut ChaCha8Rng, n: usize, l: usize) -> Matrix {
    let data = (0..n * l).map(|_| rng.random_range(0.0..1.0)).collect();
    Matrix::from_vec(n, l, data).unwrap()
}

fn central_fd(m: &Measure, b: &Matrix, h: f64) -> Matrix {
    let mut g = Matrix::zeros(b.rows(), b.cols());
    for i in 0..b.rows() {
        for k in 0..b.cols() {
            let (mut p, mut q) = (b.clone(), b.clone());
            p[(i, k)] += h;
            q[(i, k)] -= h;
            g[(i, k)] = (m.value(&p) - m.value(&q)) / (2.0 * h);
        }
    }
    g
}

/// max |g - fd| <= tol * scale, with scale = max(max |g|, floor). Relative to the
/// gradient's largest entry rather than entry-wise, so that entries which are
/// (near) zero are not held to a relative bound against zero.
fn assert_close(what: &str, g: &Matrix, fd: &Matrix, tol: f64, floor: f64) {
    let scale = g.as_slice().iter().fold(floor, |m, v| m.max(v.abs()));
    let err = g
        .as_slice()
        .iter()
        .zip(fd.as_slice())
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        err <= tol * scale,
        "{what}: max error {err:e} > {tol:e} * {scale:e}\n grad {g:?}\n fd {fd:?}"
    );
}

fn weights(rng: &mut ChaCha8Rng, l: usize) -> Vec<f64> {
    (0..l).map(|_| rng.random_range(0.5..2.0)).collect()
}

#[test]
fn gradients_match_finite_differences_on_random_inputs() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for kind in all_kinds() {
        for (n, l) in [(2, 1), (3, 2), (5, 3), (8, 4), (10, 6)] {
            let m = Measure::new(kind, weights(&mut rng, l));
            let b = random_matrix(&mut rng, n, l);
            let g = m.grad(&b);
            assert!(g.as_slice().iter().all(|v| v.is_finite()));
            assert_close(
                &format!("{kind:?} n={n} l={l}"),
                &g,
                &central_fd(&m, &b, 1e-6),
                1e-6,
                1e-300,
            );
        }
    }
}

/// Rows 0 = 1 and 3 = 4. For `mean_pairwise` the duplicate pairs sit at the
/// kink of the norm: the measure is not differentiable there and the library
/// returns the documented subgradient (0 for a zero difference). A central
/// difference of an even function is exactly 0 too, so central FD and the
/// subgradient agree, and the other pairs are checked as usual.
#[test]
fn pairwise_gradients_at_duplicated_rows_are_the_central_subgradient() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for norm in NORMS {
        let m = Measure::new(MeasureKind::MeanPairwise { norm }, weights(&mut rng, 3));
        let mut b = random_matrix(&mut rng, 6, 3);
        for k in 0..3 {
            b[(1, k)] = b[(0, k)];
            b[(4, k)] = b[(3, k)];
        }
        let g = m.grad(&b);
        assert_close(
            &format!("{norm:?}"),
            &g,
            &central_fd(&m, &b, 1e-6),
            1e-6,
            1e-300,
        );
        // And the gradient is not trivially zero: the other pairs still pull.
        assert!(g.as_slice().iter().any(|v| v.abs() > 1e-3));
    }
}

/// For the DPP with duplicated rows det K = 0, K is singular, and the gradient
/// goes through the adjugate computed from minors. Every cofactor that meets a
/// non-zero kernel gradient vanishes (its minor keeps two equal rows or
/// columns), so the exact gradient is 0: FD must agree to 1e-6 of the kernel's
/// own scale (its entries are at most 1). The Laplacian has a kink at the
/// duplicate pair, so its central FD error is O(h): h = 1e-8 there.
#[test]
fn dpp_gradients_at_duplicated_rows() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for kind in all_kinds()
        .into_iter()
        .filter(|k| matches!(k, MeasureKind::Dpp { .. }))
    {
        let m = Measure::new(kind, weights(&mut rng, 3));
        let mut b = random_matrix(&mut rng, 5, 3);
        for k in 0..3 {
            b[(2, k)] = b[(0, k)];
        }
        let (v, g) = m.value_and_grad(&b);
        assert_eq!(v, 0.0, "{kind:?}");
        assert!(
            g.as_slice().iter().all(|x| x.abs() < 1e-15),
            "{kind:?}: {g:?}"
        );
        assert_close(
            &format!("{kind:?}"),
            &g,
            &central_fd(&m, &b, 1e-8),
            1e-6,
            1.0,
        );
    }
}

/// Near-duplicates make K nearly singular, which is where det · K^{-1} loses
/// accuracy and the library switches to minors: the RBF at a gap of 1e-4 has a
/// pivot ratio of ~5e-7 (< 1e-6, minors), at 3e-4 ~5e-6 (inverse). Here the
/// gradient is far from zero and is checked relatively. The RBF is smooth, so
/// FD may step across the near-duplicate. (Closer still, at a gap of 1e-6,
/// det ≈ 1e-12 and f64 central differences themselves have a relative error
/// of ~1e-5, so FD cannot check 1e-6 there.)
#[test]
fn dpp_gradients_near_duplicated_rows() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    for (kind, gap, h) in [
        (
            MeasureKind::Dpp {
                kernel: Kernel::Rbf { bandwidth: 0.5 },
            },
            1e-4,
            1e-6,
        ),
        (
            MeasureKind::Dpp {
                kernel: Kernel::Rbf { bandwidth: 0.5 },
            },
            3e-4,
            1e-5,
        ),
        (
            MeasureKind::Dpp {
                kernel: Kernel::Rbf { bandwidth: 0.5 },
            },
            1e-3,
            1e-6,
        ),
        (
            MeasureKind::Dpp {
                kernel: Kernel::Laplacian {
                    norm: Norm::L2,
                    bandwidth: 2.0,
                },
            },
            1e-3,
            1e-8,
        ),
    ] {
        let m = Measure::new(kind, vec![1.0; 3]);
        let mut b = random_matrix(&mut rng, 4, 3);
        for k in 0..3 {
            b[(1, k)] = b[(0, k)] + gap * (k as f64 + 1.0);
        }
        let g = m.grad(&b);
        assert_close(
            &format!("{kind:?} gap {gap}"),
            &g,
            &central_fd(&m, &b, h),
            1e-6,
            1e-300,
        );
    }
}

fn permutation_case() -> impl Strategy<Value = (Vec<Vec<f64>>, Vec<usize>)> {
    (1usize..8, 1usize..5).prop_flat_map(|(n, l)| {
        let rows = prop::collection::vec(prop::collection::vec(-2.0f64..2.0, l), n);
        let perm = Just((0..n).collect::<Vec<usize>>()).prop_shuffle();
        (rows, perm)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn every_measure_is_permutation_invariant((rows, perm) in permutation_case()) {
        let l = rows[0].len();
        let b = Matrix::from_rows(&rows).unwrap();
        let permuted: Vec<Vec<f64>> = perm.iter().map(|&p| rows[p].clone()).collect();
        let pb = Matrix::from_rows(&permuted).unwrap();
        for kind in all_kinds() {
            let m = Measure::new(kind, vec![1.5; l]);
            let (v, g) = m.value_and_grad(&b);
            let (pv, pg) = m.value_and_grad(&pb);
            prop_assert!((v - pv).abs() <= 1e-12 * v.abs().max(1.0), "{:?}: {} vs {}", kind, v, pv);
            prop_assert!(v >= -1e-12, "{:?}: negative diversity {}", kind, v);
            let scale = g.as_slice().iter().fold(1.0f64, |s, x| s.max(x.abs()));
            for (i, &p) in perm.iter().enumerate() {
                for k in 0..l {
                    prop_assert!((pg[(i, k)] - g[(p, k)]).abs() <= 1e-10 * scale, "{:?}", kind);
                }
            }
        }
    }
}

fn problem(src: &str) -> (String, Option<Problem>) {
    match parse_str(src, "div.yaml")
        .and_then(|c| c.build(&["game_time".into(), "torque[0]".into(), "torque[1]".into()]))
    {
        Ok(m) => panic!("accepted: {m:?}"),
        Err(e) => (e.to_string(), e.problem().cloned()),
    }
}

#[test]
fn unknown_key_has_location_and_suggestion() {
    let (msg, _) = problem("measure: mean_pairwise\nnrom: l2\n");
    assert_eq!(
        msg,
        "div.yaml:2:1: unknown field `nrom`, did you mean `norm`?"
    );
    let (msg, _) = problem("diversity:\n  measure: dpp\n  kernel: { kind: rbf, bandwith: 1 }\n");
    assert!(msg.starts_with("div.yaml:3:"), "{msg}");
    assert!(
        msg.contains("unknown field `bandwith`, did you mean `bandwidth`?"),
        "{msg}"
    );
}

#[test]
fn bad_values_have_location_and_suggestion() {
    let (msg, _) = problem("measure: mean_pairwise\nnorm: l3\n");
    assert!(
        msg.starts_with("div.yaml:2:7: unknown value `l3`, did you mean"),
        "{msg}"
    );
    let (msg, _) = problem("measure: dppp\n");
    assert!(msg.contains("did you mean `dpp`?"), "{msg}");
    let (msg, _) = problem("measure: dpp\nkernel: { kind: laplacian, bandwidth: -1 }\n");
    assert!(
        msg.starts_with("div.yaml:2:") && msg.contains("bandwidth must be a finite number > 0"),
        "{msg}"
    );
    let (msg, _) = problem("measure: dpp\nkernel: { kind: rbf, norm: l1 }\n");
    assert!(
        msg.starts_with("div.yaml:2:22: the rbf kernel is always over squared l2"),
        "{msg}"
    );
    let (msg, _) = problem("measure: dpp\nnorm: l1\n");
    assert!(
        msg.starts_with("div.yaml:2:1: a top-level `norm` applies only to mean_pairwise"),
        "{msg}"
    );
}

#[test]
fn unknown_bd_name_in_weights() {
    let (msg, p) = problem("measure: mean_pairwise\nweights:\n  game_time: 1\n  torqe: 2\n");
    assert_eq!(
        msg,
        "div.yaml:4:3: unknown BD `torqe` in `weights`, did you mean `torque`?"
    );
    assert!(matches!(p, Some(Problem::UnknownBd { .. })));
}

#[test]
fn defaults_follow_the_paper() {
    let names: Vec<String> = vec!["a".into()];
    let m = parse_str("measure: mean_pairwise\n", "x")
        .unwrap()
        .build(&names)
        .unwrap();
    assert_eq!(m.kind(), MeasureKind::MeanPairwise { norm: Norm::L2 });
    let m = parse_str("diversity:\n  measure: dpp\nlambda: 3\n", "x")
        .unwrap()
        .build(&names)
        .unwrap();
    assert_eq!(
        m.kind(),
        MeasureKind::Dpp {
            kernel: Kernel::Laplacian {
                norm: Norm::L1,
                bandwidth: 2.0
            }
        }
    );
}

/// The public code's distances (reference notes): the sum of squared L2
/// distances for training, the RMS entry difference for evaluation — values
/// computed here by hand on a 3 × 2 matrix, read from YAML.
#[test]
fn public_code_distances_squared_l2_and_rms() {
    let names: Vec<String> = vec!["a".into(), "b".into()];
    let b = Matrix::from_vec(3, 2, vec![0.0, 0.0, 0.3, 0.4, 1.0, 0.0]).unwrap();
    // Pairs: (0,1) d = (0.3, 0.4); (0,2) d = (1, 0); (1,2) d = (0.7, -0.4).
    let sq = [0.25, 1.0, 0.49 + 0.16];
    let pairwise = |norm: &str| {
        parse_str(&format!("measure: mean_pairwise\nnorm: {norm}\n"), "x")
            .unwrap()
            .build(&names)
            .unwrap()
            .value(&b)
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / 3.0;
    assert!((pairwise("l2_squared") - mean(&sq)).abs() < 1e-15);
    let rms: Vec<f64> = sq.iter().map(|s: &f64| (s / 2.0).sqrt()).collect();
    assert!((pairwise("rms") - mean(&rms)).abs() < 1e-15);
}
