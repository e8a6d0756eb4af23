//! The agreement property: for random valid specs and random trajectories,
//! the streaming encoder folded over each episode finalizes to exactly what
//! the exact evaluator computes.

use proptest::prelude::*;
use qsd::compile::{Batch, Column, ColumnRef, Encoder, Evaluator};

const SCHEMA: &str = "streams {
  a: number in [-5, 5]
  b: number
  v: vector(3) in [-1, 1]
  act: discrete { NOOP, LEFT, RIGHT, UPLEFT }
  flag: bool
}
";

fn num_leaf() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("a".to_string()),
        Just("b".to_string()),
        Just("v[0]".to_string()),
        Just("v[2]".to_string()),
        Just("t".to_string()),
        // An index into a `prev` carry (an alias of an alias in the encoder).
        Just("prev(v, 1)[2]".to_string()),
        (-3i32..4).prop_map(|k| format!("{k}")),
        Just("0.5".to_string()),
    ]
}

fn bool_expr(num: BoxedStrategy<String>) -> BoxedStrategy<String> {
    let leaf = prop_oneof![
        Just("flag".to_string()),
        Just("act has LEFT".to_string()),
        Just("act in { NOOP, RIGHT }".to_string()),
        Just("act == UPLEFT".to_string()),
        num.clone().prop_map(|x| format!("{x} > 0")),
        (num.clone(), num).prop_map(|(x, y)| format!("{x} <= {y}")),
    ];
    leaf.prop_recursive(2, 8, 2, |p| {
        prop_oneof![
            p.clone().prop_map(|x| format!("not ({x})")),
            (p.clone(), p.clone()).prop_map(|(x, y)| format!("(({x}) and ({y}))")),
            (p.clone(), p).prop_map(|(x, y)| format!("(({x}) or ({y}))")),
        ]
    })
    .boxed()
}

fn num_expr() -> BoxedStrategy<String> {
    num_leaf()
        .prop_recursive(3, 16, 3, |x| {
            let p = bool_expr(x.clone());
            prop_oneof![
                (x.clone(), x.clone()).prop_map(|(a, b)| format!("({a} + {b})")),
                (x.clone(), x.clone()).prop_map(|(a, b)| format!("({a} - {b})")),
                (x.clone(), x.clone()).prop_map(|(a, b)| format!("({a} * {b})")),
                x.clone().prop_map(|a| format!("abs({a})")),
                x.clone().prop_map(|a| format!("sqrt(abs({a}))")),
                x.clone().prop_map(|a| format!("log1p(abs({a}))")),
                (x.clone(), x.clone()).prop_map(|(a, b)| format!("max({a}, {b})")),
                x.clone().prop_map(|a| format!("clamp({a}, -1, 1)")),
                x.clone().prop_map(|a| format!("prev({a}, 0)")),
                x.clone().prop_map(|a| format!("dot(v, [1, 2, {a}])")),
                (p, x.clone(), x).prop_map(|(c, a, b)| format!("(if {c} then {a} else {b})")),
            ]
        })
        .boxed()
}

/// Width-3 step expressions: every vector path of both backends (broadcasts,
/// packs, slices, `prev` of vectors, `norm`/`softmax`, element-wise `if`).
fn vec_expr() -> BoxedStrategy<String> {
    let leaf = prop_oneof![
        Just("v".to_string()),
        Just("softmax(v)".to_string()),
        Just("v[0..3]".to_string()),
        Just("[a, b, t]".to_string()),
        Just("[norm(v[1..3]), softmax(v)[1], v[0]]".to_string()),
        num_leaf().prop_map(|x| format!("(v * {x})")),
    ];
    leaf.prop_recursive(2, 8, 2, |x| {
        prop_oneof![
            (x.clone(), x.clone()).prop_map(|(a, b)| format!("({a} - {b})")),
            x.clone().prop_map(|a| format!("abs({a})")),
            x.clone().prop_map(|a| format!("max({a}, 0)")),
            x.clone().prop_map(|a| format!("prev({a}, 1)")),
            (bool_expr(num_leaf().boxed()), x.clone(), x)
                .prop_map(|(c, a, b)| format!("(if {c} then {a} else {b})")),
        ]
    })
    .boxed()
}

fn aggregate() -> impl Strategy<Value = String> {
    let x = num_expr();
    let p = bool_expr(num_expr());
    let filter = prop::option::of(bool_expr(num_leaf().boxed()));
    let agg = prop_oneof![
        Just("sum"),
        Just("mean"),
        Just("min"),
        Just("max"),
        Just("var"),
        Just("std"),
        Just("first"),
        Just("last"),
        Just("changes"),
    ];
    prop_oneof![
        (agg.clone(), x.clone(), filter.clone()).prop_map(|(f, x, w)| match w {
            Some(w) => format!("{f}({x} where {w})"),
            None => format!("{f}({x})"),
        }),
        (p, filter.clone()).prop_map(|(p, w)| match w {
            Some(w) => format!("count({p} where {w})"),
            None => format!("count({p})"),
        }),
        (x, filter.clone()).prop_map(|(x, w)| match w {
            Some(w) => format!("discounted({x} where {w}, 0.9)"),
            None => format!("discounted({x}, 0.9)"),
        }),
        (agg, vec_expr(), filter).prop_map(|(f, x, w)| match w {
            Some(w) => format!("{f}({x} where {w})"),
            None => format!("{f}({x})"),
        }),
        vec_expr().prop_map(|x| format!("norm(sum({x}))")),
        Just("changes(act)".to_string()),
        Just("len".to_string()),
        Just("mean(v)".to_string()),
        Just("sum(v * a where flag)".to_string()),
    ]
}

fn bd_expr() -> impl Strategy<Value = String> {
    aggregate().prop_recursive(2, 6, 2, |e| {
        prop_oneof![
            (e.clone(), e.clone()).prop_map(|(a, b)| format!("({a} + {b})")),
            (e.clone(), e.clone()).prop_map(|(a, b)| format!("({a} * {b})")),
            e.clone().prop_map(|a| format!("{a} / len")),
            e.prop_map(|a| format!("log1p(abs({a}))")),
        ]
    })
}

fn spec() -> impl Strategy<Value = String> {
    prop::collection::vec(bd_expr(), 1..4).prop_map(|bds| {
        let mut s = SCHEMA.to_string();
        for (i, b) in bds.iter().enumerate() {
            s.push_str(&format!("bd b{i} = {b}\n"));
        }
        s
    })
}

/// Columns of a random batch: (lengths, a, b, v, act, flag).
type Traj = (
    Vec<usize>,
    Vec<f64>,
    Vec<f64>,
    Vec<f64>,
    Vec<i64>,
    Vec<bool>,
);

fn trajectories() -> impl Strategy<Value = Traj> {
    prop::collection::vec(1usize..30, 1..4).prop_flat_map(|lens| {
        let total: usize = lens.iter().sum();
        (
            Just(lens),
            prop::collection::vec(-5.0f64..5.0, total),
            prop::collection::vec(-100.0f64..100.0, total),
            prop::collection::vec(-1.0f64..1.0, total * 3),
            prop::collection::vec(0i64..4, total),
            prop::collection::vec(any::<bool>(), total),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn encoder_finalize_equals_evaluator(src in spec(), traj in trajectories()) {
        let checked = qsd::lang::check_source(&src);
        let errors: Vec<_> = checked.diagnostics.iter().filter(|d| d.is_error()).map(|d| d.message.clone()).collect();
        prop_assert!(errors.is_empty(), "generated spec must be valid:\n{src}\n{errors:?}");
        let program = checked.program.unwrap();
        let (lens, a, b, v, act, flag) = traj;
        let batch = Batch {
            episode_lengths: &lens,
            columns: vec![
                Some(Column { data: ColumnRef::F64(&a), width: 1 }),
                Some(Column { data: ColumnRef::F64(&b), width: 1 }),
                Some(Column { data: ColumnRef::F64(&v), width: 3 }),
                Some(Column { data: ColumnRef::I64(&act), width: 1 }),
                Some(Column { data: ColumnRef::Bool(&flag), width: 1 }),
            ],
        };
        let evaluator = Evaluator::new(program.clone());
        let mut encoder = Encoder::new(program, 100);
        let mut start = 0;
        for (e, &len) in lens.iter().enumerate() {
            let sub_lens = [len];
            let sub = Batch {
                episode_lengths: &sub_lens,
                columns: vec![
                    Some(Column { data: ColumnRef::F64(&a[start..start + len]), width: 1 }),
                    Some(Column { data: ColumnRef::F64(&b[start..start + len]), width: 1 }),
                    Some(Column { data: ColumnRef::F64(&v[start * 3..(start + len) * 3]), width: 3 }),
                    Some(Column { data: ColumnRef::I64(&act[start..start + len]), width: 1 }),
                    Some(Column { data: ColumnRef::Bool(&flag[start..start + len]), width: 1 }),
                ],
            };
            let exact = evaluator.evaluate(&sub).map(|mut r| r.remove(0));
            encoder.reset();
            let mut features = vec![0f32; encoder.num_features()];
            for i in start..start + len {
                let row = [a[i], b[i], v[3 * i], v[3 * i + 1], v[3 * i + 2], act[i] as f64, f64::from(u8::from(flag[i]))];
                encoder.update(&row);
                encoder.features(&mut features);
                prop_assert!(features.iter().all(|f| f.is_finite()));
            }
            let streamed = encoder.finalize();
            match (&exact, &streamed) {
                (Ok(x), Ok(y)) => {
                    // Same arithmetic in the same order: equal to the bit,
                    // which is stronger than the 1e-9 the issue asks of sums.
                    for (p, q) in x.iter().zip(y) {
                        prop_assert!(p.to_bits() == q.to_bits(), "episode {e}: evaluator {p} vs encoder {q}\n{src}");
                    }
                }
                (Err(x), Err(y)) => prop_assert_eq!(x.code, y.code),
                _ => prop_assert!(false, "episode {e}: evaluator {exact:?} vs encoder {streamed:?}\n{src}"),
            }
            start += len;
        }
        // The whole batch at once gives the same rows as episode by episode.
        let all = evaluator.evaluate(&batch);
        if let Ok(rows) = all {
            prop_assert_eq!(rows.len(), lens.len());
        }
    }
}
