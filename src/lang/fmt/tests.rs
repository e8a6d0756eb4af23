use super::format;

fn fmt(src: &str) -> String {
    format(src).unwrap_or_else(|d| panic!("{}: {}", d.code.id(), d.message))
}

#[test]
fn canonical_layout_spaces_operators_and_splits_streams() {
    let src = "env  cartpole\nstreams{x:number in[-1,1] a:discrete{L,R}}\nconst k=2 let v=mean(x)*k\nbd   v2=v^2   scale 1/4";
    insta::assert_snapshot!(fmt(src), @r"
    env cartpole
    streams {
        x: number in [-1, 1]
        a: discrete { L, R }
    }
    const k = 2
    let v = mean(x) * k
    bd v2 = v ^ 2 scale 1 / 4
    ");
}

#[test]
fn only_needed_parentheses_are_kept() {
    let src = "bd a = ((x + 1)) * (y - (z - w)) - (-(-q)) + (p ^ 2) ^ 3 + -(x ^ 2)\n\
               bd b = count(not (x > 1 and (y or z)))\nbd c = mean((a + b)[0] where (t > 1))\n\
               bd d = sum(if (c) then (1) else 2) in [0, (1 + 1)]";
    insta::assert_snapshot!(fmt(src), @r"
    bd a = (x + 1) * (y - (z - w)) - -(-q) + (p ^ 2) ^ 3 + -x ^ 2
    bd b = count(not (x > 1 and (y or z)))
    bd c = mean((a + b)[0] where t > 1)
    bd d = sum(if c then 1 else 2) in [0, 1 + 1]
    ");
}

#[test]
fn comments_stay_where_they_were() {
    let src = "# head\n\n\nenv atari   # the schema\n# about k\nconst k = 1#tight\n\n\
               streams { # open\n  # first\n  x: number   # trailing\n\n  y: bool\n  # last\n}\n\
               bd b = mean(x) # end\n# tail\n";
    insta::assert_snapshot!(fmt(src), @r"
    # head

    env atari # the schema
    # about k
    const k = 1 #tight

    streams { # open
        # first
        x: number # trailing

        y: bool
        # last
    }
    bd b = mean(x) # end
    # tail
    ");
}

#[test]
fn an_item_with_a_comment_inside_is_kept_as_written() {
    let src = "let  a = 1 +   # one\n    2\nbd b =   a\n";
    insta::assert_snapshot!(fmt(src), @r"
    let  a = 1 +   # one
        2
    bd b = a
    ");
}

#[test]
fn formatting_is_idempotent_and_keeps_numbers_exact() {
    let src = "bd x = mean(v) * 1e-30 + 0.1 + 123456789012345680000 + .5 + 1.";
    let once = fmt(src);
    assert_eq!(
        once,
        "bd x = mean(v) * 1e-30 + 0.1 + 1.2345678901234568e20 + 0.5 + 1\n"
    );
    assert_eq!(fmt(&once), once);
}

#[test]
fn a_syntax_error_is_reported_not_formatted() {
    let d = format("bd x = mean(").unwrap_err();
    assert_eq!(d.code.id(), crate::diag::codes::Code::Syntax.id());
}

#[test]
fn empty_and_comment_only_specs() {
    assert_eq!(fmt(""), "");
    assert_eq!(fmt("\n\n# only\n\n"), "# only\n");
    assert_eq!(fmt("streams {  }\nbd a = 1"), "streams {}\nbd a = 1\n");
}

#[test]
fn a_spec_over_the_size_limit_is_refused() {
    let big = "# pad\n".repeat(crate::lang::limits::MAX_SPEC_BYTES / 6 + 1);
    let d = format(&big).unwrap_err();
    assert_eq!(d.code, crate::diag::codes::Code::Limit);
}

#[test]
fn cr_only_line_ends_end_comments() {
    let out = format("env atari\r# c\rbd b = 1 # d\rbd e = 2\r").expect("formats");
    assert_eq!(out, "env atari\n# c\nbd b = 1 # d\nbd e = 2\n");
}
