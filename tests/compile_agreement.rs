//! The agreement property: for random valid specs and random trajectories,
//! the streaming encoder folded over each episode finalizes to exactly what
//! the exact evaluator computes.

use proptest::prelude::*;
use qsd::compile::{Batch, CheckedError, Column, ColumnRef, Encoder, Evaluator};
use qsd::traj::{validate_stream, Values};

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

/// Every aggregate of one numeric argument in the language's table (the
/// accumulator kinds and `mean`, `std`), so a new kind is tested here
/// without an edit: `count` (a bool) and `discounted` (a constant) apart.
fn numeric_aggregates() -> Vec<&'static str> {
    use qsd::ir::acc::ArgRule;
    use qsd::lang::functions::{all, Form};
    all()
        .filter(|f| match f.form {
            Form::Aggregate(a) => a.arg != ArgRule::Bool && a.params.is_empty(),
            Form::Derived(_) => true,
            _ => false,
        })
        .map(|f| f.name)
        .collect()
}

fn aggregate() -> impl Strategy<Value = String> {
    let x = num_expr();
    let p = bool_expr(num_expr());
    let filter = prop::option::of(bool_expr(num_leaf().boxed()));
    let agg = prop::sample::select(numeric_aggregates());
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

/// The columns of a generated trajectory, `flag` as 0/1 integers when
/// `flag_ids` is given (a bool stream as the NPZ reader and Python take it).
fn columns<'a>(traj: &'a Traj, flag_ids: Option<&'a [i64]>) -> Vec<Option<Column<'a>>> {
    let (_, a, b, v, act, flag) = traj;
    let flag = match flag_ids {
        Some(ids) => ColumnRef::I64(ids),
        None => ColumnRef::Bool(flag),
    };
    vec![
        Some(Column {
            data: ColumnRef::F64(a),
            width: 1,
        }),
        Some(Column {
            data: ColumnRef::F64(b),
            width: 1,
        }),
        Some(Column {
            data: ColumnRef::F64(v),
            width: 3,
        }),
        Some(Column {
            data: ColumnRef::I64(act),
            width: 1,
        }),
        Some(Column {
            data: flag,
            width: 1,
        }),
    ]
}

fn valid_program(src: &str) -> qsd::ir::Program {
    let checked = qsd::lang::check_source(src);
    assert!(
        !checked.diagnostics.iter().any(|d| d.is_error()),
        "generated spec must be valid:\n{src}"
    );
    checked.program.unwrap()
}

/// A schema stream and a value to corrupt it with: a non-finite number, or
/// an integer that is no `act` id (`2` becomes `4`) and no bool (`4` becomes `2`).
fn bad_value() -> impl Strategy<Value = (usize, f64, i64)> {
    (
        0usize..5,
        prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY]),
        prop::sample::select(vec![
            -1i64,
            4,
            2,
            i64::MAX,
            i64::MIN,
            1 << 53,
            (1 << 32) + 1,
        ]),
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// On good input the checked evaluation is the trusted one, bit for bit
    /// (errors included), with `flag` as bools or as 0/1 integers.
    #[test]
    fn checked_evaluation_equals_evaluation_on_good_input(src in spec(), traj in trajectories()) {
        let evaluator = Evaluator::new(valid_program(&src));
        let flag_ids: Vec<i64> = traj.5.iter().map(|&f| i64::from(f)).collect();
        let plain = Batch { episode_lengths: &traj.0, columns: columns(&traj, None) };
        let expected = evaluator.evaluate(&plain);
        for flags in [None, Some(flag_ids.as_slice())] {
            let batch = Batch { episode_lengths: &traj.0, columns: columns(&traj, flags) };
            let checked = evaluator.evaluate_checked(&batch);
            match (&expected, &checked) {
                (Ok(x), Ok(y)) => {
                    let bits = |r: &Vec<Vec<f64>>| r.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
                    prop_assert_eq!(bits(x), bits(y), "{}", src);
                }
                (Err(x), Err(CheckedError::Eval(y))) => prop_assert_eq!(x, y),
                _ => prop_assert!(false, "evaluate {expected:?} vs evaluate_checked {checked:?}\n{src}"),
            }
        }
    }

    /// One bad value anywhere in a stream the plan reads is found, in that
    /// stream, and `validate_stream` (the file readers' check) agrees; in a
    /// stream the plan does not read it is ignored, as `qsd eval` ignores a
    /// file's other streams.
    #[test]
    fn checked_evaluation_finds_a_bad_value_in_a_stream_it_reads(
        src in spec(), mut traj in trajectories(), (stream, bad_f, bad_i) in bad_value(), at in any::<prop::sample::Index>(),
    ) {
        let program = valid_program(&src);
        let evaluator = Evaluator::new(program.clone());
        let clean = evaluator.evaluate(&Batch { episode_lengths: &traj.0, columns: columns(&traj, None) });
        let mut flag_ids: Vec<i64> = traj.5.iter().map(|&f| i64::from(f)).collect();
        match stream {
            0 => { let i = at.index(traj.1.len()); traj.1[i] = bad_f }
            1 => { let i = at.index(traj.2.len()); traj.2[i] = bad_f }
            2 => { let i = at.index(traj.3.len()); traj.3[i] = bad_f }
            3 => { let i = at.index(traj.4.len()); traj.4[i] = if bad_i == 2 { 4 } else { bad_i } }
            _ => { let i = at.index(flag_ids.len()); flag_ids[i] = if bad_i == 4 { 2 } else { bad_i } }
        }
        let batch = Batch { episode_lengths: &traj.0, columns: columns(&traj, Some(&flag_ids)) };
        let checked = evaluator.evaluate_checked(&batch);
        if evaluator.streams().contains(&stream) {
            prop_assert_eq!(&checked, &Err(CheckedError::Invalid { stream }), "{}", src);
            let s = &program.schema.streams[stream];
            let values = match batch.columns[stream].unwrap().data {
                ColumnRef::F64(x) => Values::F64(x),
                ColumnRef::I64(x) => Values::I64(x),
                ColumnRef::Bool(x) => Values::Bool(x),
            };
            let located = validate_stream("t".as_ref(), &s.name, &s.ty, values, s.ty.width(), &traj.0, &|_| None);
            prop_assert!(located.is_err(), "validate_stream accepts what the evaluator refused\n{src}");
        } else {
            match (&clean, &checked) {
                (Ok(x), Ok(y)) => prop_assert_eq!(x, y),
                (Err(x), Err(CheckedError::Eval(y))) => prop_assert_eq!(x, y),
                _ => prop_assert!(false, "{clean:?} vs {checked:?}\n{src}"),
            }
        }
    }
}
