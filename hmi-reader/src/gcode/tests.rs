//! Tests of the parser, printer, structure and tolerant reader; property tests for the round trip.

use super::*;
use proptest::prelude::*;

const FIXTURE: &str = include_str!("../../tests/fixtures/mixed.ngc");

#[test]
fn the_fixture_parses_and_prints_back_to_the_same_tree() {
    let p = parse_program(FIXTURE).unwrap();
    assert_eq!(p.blocks.len(), FIXTURE.lines().count());
    let again = parse_program(&p.to_string()).unwrap();
    assert_eq!(again, p);
    assert!(p.blocks[0].tape_mark);
    assert_eq!(p.blocks[1].items[0], Item::ProgramNumber { number: 1234 });
    assert!(p.blocks[7].block_delete);
    assert_eq!(p.blocks[7].line_number(), Some(30));
    let named = &p.blocks[27];
    let Item::OWord(o) = &named.items[0] else {
        panic!("{named:?}")
    };
    assert_eq!(o.name, OName::Named("namedsub".into()));
    assert_eq!(o.keyword, OKeyword::Call);
}

#[test]
fn every_item_of_the_fixture_serialises_to_json() {
    // `tend read-hmi --json` prints each program block's items; an item serde cannot write
    // (an integer inside an internally tagged variant) made it panic on `O1234`.
    let p = parse_program(FIXTURE).unwrap();
    for b in &p.blocks {
        for item in &b.items {
            let v = serde_json::to_value(item);
            assert!(v.is_ok(), "{item:?}: {v:?}");
        }
    }
    assert_eq!(
        serde_json::to_value(&p.blocks[1].items[0]).unwrap(),
        serde_json::json!({"kind": "program_number", "number": 1234})
    );
}

#[test]
fn structure_names_the_modal_groups_and_m_codes() {
    let p = parse_program(FIXTURE).unwrap();
    let b = &p.blocks[5];
    let m = block_modal(b).unwrap();
    assert_eq!(m.units, Some(Units::Millimetre));
    assert_eq!(m.distance, Some(Distance::Absolute));
    assert_eq!(m.plane, Some(Plane::Xy));
    assert_eq!(m.feed_mode, Some(FeedMode::PerMinute));
    let s = summarize(&p).unwrap();
    assert_eq!(s.m_codes, vec![Code(30), Code(80), Code(300)]);
    assert_eq!(
        s.distance,
        Some(Distance::Absolute),
        "G90 on line 34 comes last"
    );
    assert_eq!(s.motion, Some(Motion::Linear));
    let g382 = parse_block("G38.2 Z-5 F10", 1).unwrap();
    assert_eq!(block_modal(&g382).unwrap().motion, Some(Motion::Probe));
}

#[test]
fn two_codes_of_one_group_are_an_error_at_the_second() {
    let b = parse_block("G0 G1 X1", 7).unwrap();
    let e = block_modal(&b).unwrap_err();
    assert_eq!((e.line, e.column), (7, 4));
    assert!(e.message.contains("G1 and G0"), "{e}");
    assert!(block_modal(&parse_block("M3 M5", 1).unwrap()).is_err());
}

#[test]
fn errors_say_where_and_what_to_do() {
    let cases = [
        ("G1 X", 5, "needs a value"),
        ("G1 X[1+2", 5, "not closed"),
        ("G1 (open", 4, "comment not closed"),
        ("G1 X1 * 2", 7, "where a word was expected"),
        ("o100 frobnicate", 6, "O-word keyword"),
        ("o100 if", 1, "takes 1 bracketed"),
        ("#1 2", 4, "expected `=`"),
        ("G1 X[1 2]", 8, "expected an operator"),
        ("G1 X.", 5, "at least one digit"),
        ("% G1", 3, "tape mark"),
    ];
    for (line, col, what) in cases {
        let e = parse_block(line, 3).unwrap_err();
        assert_eq!((e.line, e.column), (3, col), "{line:?}: {e}");
        assert!(e.to_string().contains(what), "{line:?}: {e}");
        assert!(!e.hint.is_empty());
    }
}

#[test]
fn case_and_spaces_do_not_matter_outside_comments() {
    let a = parse_block("g 1 x 1.5 y-2 (Mixed Case)", 1).unwrap();
    let b = parse_block("G1X1.5Y-2(Mixed Case)", 1).unwrap();
    assert_eq!(a, b);
    let Item::Comment(c) = &a.items[3] else {
        panic!()
    };
    assert_eq!(c.text, "Mixed Case");
}

#[test]
fn tolerant_reading_fixes_the_usual_ocr_confusions() {
    for (ocr, want) in [
        ("G0l X5", "G01 X5"),
        ("GO1 X1O.5 Y-2", "G01 X10.5 Y-2"),
        ("N1O G2l X5 Y5 I2.5 J0", "N10 G21 X5 Y5 I2.5 J0"),
        ("G1 X2 22.5", "G1 X2 Z2.5"),
        ("M3 51200", "M3 S1200"),
        ("T8 M6 B8", "T8 M6 B8"),
        ("G1 X1 Y1 F1OO", "G1 X1 Y1 F100"),
        ("o1O0 5ub", "o100 sub"),
    ] {
        let r = repair(ocr).unwrap_or_else(|| panic!("{ocr:?} not read"));
        assert_eq!(r.text, want, "{ocr:?}");
        assert!(r.score > 0.0 && r.score <= 1.0);
        assert_eq!(
            r.fixes.len(),
            ocr.chars()
                .zip(want.chars())
                .filter(|(a, b)| a != b)
                .count()
        );
    }
    let clean = repair("G1 X10 Y20 F300").unwrap();
    assert!(clean.fixes.is_empty());
    assert_eq!(clean.score, 1.0);
}

#[test]
fn status_text_is_not_gcode() {
    for t in [
        "OPERATION: JOG",
        "FEED HOLD",
        "MEM STRT MTN ***",
        "EMERGENCY STOP",
        "RESET",
    ] {
        assert!(repair(t).is_none(), "{t:?} read as G-code");
    }
}

fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        (0u32..100).prop_map(f64::from),
        (-100_000i64..100_000).prop_map(|v| v as f64 / 1000.0),
    ]
}

fn name() -> impl Strategy<Value = String> {
    "[a-z_][a-z0-9_]{0,8}"
}

fn leaf() -> impl Strategy<Value = Expr> {
    prop_oneof![
        number().prop_map(Expr::Number),
        (1u32..5400)
            .prop_map(|n| Expr::Param(Param::Numbered(Box::new(Expr::Number(f64::from(n)))))),
        name().prop_map(|n| Expr::Param(Param::Named(n))),
    ]
}

/// Expressions as the parser builds them: binary trees only inside brackets, children of a
/// binary node are leaves or bracketed groups.
fn expr() -> impl Strategy<Value = Expr> {
    leaf().prop_recursive(3, 16, 3, |inner| {
        let operand = prop_oneof![leaf(), inner.clone().prop_map(|e| Expr::Group(Box::new(e))),];
        prop_oneof![
            inner.clone().prop_map(|e| Expr::Group(Box::new(e))),
            (0..Func::ALL.len(), inner.clone())
                .prop_map(|(f, e)| Expr::Func(Func::ALL[f], Box::new(e))),
            (inner.clone(), inner.clone()).prop_map(|(y, x)| Expr::Atan(Box::new(y), Box::new(x))),
            (0..BinOp::ALL.len(), operand.clone(), operand).prop_map(|(o, a, b)| Expr::Binary(
                BinOp::ALL[o],
                Box::new(a),
                Box::new(b)
            )),
            inner.prop_map(|e| Expr::Neg(Box::new(Expr::Group(Box::new(e))))),
        ]
    })
}

/// A word value: a number, a parameter, or a bracketed expression.
fn value() -> impl Strategy<Value = Expr> {
    prop_oneof![
        3 => number().prop_map(Expr::Number),
        1 => leaf(),
        1 => expr().prop_map(|e| Expr::Group(Box::new(e))),
    ]
}

fn item() -> impl Strategy<Value = Item> {
    let letters: Vec<char> = "ABCDEFGHIJKLMNPQRSTUVWXYZ".chars().collect();
    prop_oneof![
        6 => (proptest::sample::select(letters), value()).prop_map(|(letter, value)| Item::Word(Word { letter, value })),
        1 => (name(), value()).prop_map(|(n, value)| Item::Assign { param: Param::Named(n), value }),
        1 => "[ -'*-~]{0,20}".prop_map(|text| Item::Comment(Comment { text, style: CommentStyle::Paren })),
    ]
}

fn oword() -> impl Strategy<Value = Item> {
    (
        0..OKeyword::ALL.len(),
        prop_oneof![
            (1u64..1000).prop_map(OName::Number),
            name().prop_map(OName::Named)
        ],
        proptest::collection::vec(expr(), 0..3),
    )
        .prop_map(|(k, name, mut args)| {
            let keyword = OKeyword::ALL[k];
            let (lo, hi) = keyword.arity();
            while args.len() < lo {
                args.push(Expr::Number(1.0));
            }
            args.truncate(hi);
            Item::OWord(OWord {
                name,
                keyword,
                ignored: String::new(),
                args,
            })
        })
}

fn block() -> impl Strategy<Value = Block> {
    prop_oneof![
        4 => (any::<bool>(), proptest::collection::vec(item(), 0..8)).prop_map(|(block_delete, items)| Block { block_delete, items, ..Block::default() }),
        1 => oword().prop_map(|o| Block { items: vec![o], ..Block::default() }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn random_programs_round_trip_through_print_and_parse(blocks in proptest::collection::vec(block(), 1..12)) {
        let p = Program { blocks };
        let text = p.to_string();
        let back = parse_program(&text).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        prop_assert_eq!(back, p, "{}", text);
    }

    #[test]
    fn the_parser_never_panics(s in "\\PC{0,60}") {
        let _ = parse_block(&s, 1);
        let _ = repair(&s);
    }
}
