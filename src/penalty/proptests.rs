//! Property tests on random formulas, with a small generator on `StdRng`: printed trees
//! parse back to the same tree and program; the compiled program agrees with the tree
//! walker bit for bit (`eval`, and `sum` against a sequential loop); random bytes and token soups give an
//! error or a value, never a panic.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::{extract_design, parse, Limits, PenaltyKind, Program};

const V: PenaltyKind = PenaltyKind::Voltage;
const B: PenaltyKind = PenaltyKind::Branch;

fn lim() -> Limits {
    Limits::default()
}

/// A random well-formed voltage formula, in a random mix of the accepted spellings.
fn gen(rng: &mut StdRng, depth: u32) -> String {
    let leaf = |rng: &mut StdRng| -> String {
        match rng.random_range(0..9) {
            0..=2 => "v".into(),
            3 => ["v_min", "v_max", "s_max"][rng.random_range(0..3)].into(),
            4 => format!("{}", rng.random_range(0..20)),
            5 => format!("{:.3}", rng.random_range(0.0..3.0)),
            6 => format!("{}e-{}", rng.random_range(1..9), rng.random_range(0..4)),
            7 => format!("{}.5E+{}", rng.random_range(0..3), rng.random_range(0..3)),
            _ => "0.95".into(),
        }
    };
    if depth == 0 || rng.random_bool(0.25) {
        return leaf(rng);
    }
    let sub = |rng: &mut StdRng| gen(rng, depth - 1);
    // An operand: bare or parenthesised (both are well-formed for the binary operators).
    let operand = |rng: &mut StdRng| {
        let e = sub(rng);
        if rng.random_bool(0.5) {
            format!("({e})")
        } else {
            e
        }
    };
    match rng.random_range(0..8) {
        0..=2 => {
            const OPS: [&str; 18] = [
                "+", "-", "*", "/", "**", "^", "<", "<=", ">", ">=", "==", "!=", "and", "or", "&&",
                "||", "+", "*",
            ];
            let op = OPS[rng.random_range(0..OPS.len())];
            format!("{} {op} {}", operand(rng), operand(rng))
        }
        3 => format!(
            "-{}",
            if rng.random_bool(0.5) {
                leaf(rng)
            } else {
                format!("({})", sub(rng))
            }
        ),
        4 => format!(
            "({} {})",
            ["not", "!"][rng.random_range(0..2)],
            operand(rng)
        ),
        5 => format!(
            "({} if {} else {})",
            operand(rng),
            operand(rng),
            operand(rng)
        ),
        6 => format!("if({}, {}, {})", sub(rng), sub(rng), sub(rng)),
        _ => {
            let (name, n) = [
                ("abs", 1),
                ("exp", 1),
                ("ln", 1),
                ("log", 1),
                ("log", 2),
                ("log10", 1),
                ("sqrt", 1),
                ("pow", 2),
                ("clamp", 3),
                ("min", 2),
                ("max", 3),
                ("min", 4),
            ][rng.random_range(0..12)];
            let args: Vec<String> = (0..n).map(|_| sub(rng)).collect();
            format!("{name}({})", args.join(", "))
        }
    }
}

fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

#[test]
fn printed_formulas_parse_back_to_the_same_tree_and_program() {
    let mut rng = StdRng::seed_from_u64(4);
    for _ in 0..3000 {
        let text = gen(&mut rng, 5);
        let tree = parse(&text, V, &lim()).unwrap_or_else(|e| panic!("generated {text:?}: {e}"));
        let printed = tree.to_formula();
        let again =
            parse(&printed, V, &lim()).unwrap_or_else(|e| panic!("printed {printed:?}: {e}"));
        assert_eq!(tree, again, "{text}\n{printed}");
        assert_eq!(
            Program::compile(&text, V, &lim()).unwrap(),
            Program::compile(&printed, V, &lim()).unwrap()
        );
    }
}

#[test]
fn compiled_evaluation_equals_tree_walking() {
    let mut rng = StdRng::seed_from_u64(5);
    for _ in 0..3000 {
        let text = gen(&mut rng, 5);
        let tree = parse(&text, V, &lim()).unwrap();
        let p = Program::compile(&text, V, &lim()).unwrap();
        let mut xs: Vec<f64> = (0..20).map(|_| rng.random_range(-0.5..2.5)).collect();
        xs.extend([0.0, 1.0, 0.95, 1.05, -1.0]);
        for &x in &xs {
            assert!(
                same(p.eval(x), tree.eval(x)),
                "{text} at {x}: {} vs {}",
                p.eval(x),
                tree.eval(x)
            );
        }
        let looped = xs.iter().fold(0.0, |acc, &x| acc + tree.eval(x));
        assert!(same(p.sum(&xs), looped), "{text}: sum");
    }
}

#[test]
fn random_bytes_and_token_soups_never_panic() {
    let mut rng = StdRng::seed_from_u64(6);
    let check = |text: &str| {
        for kind in [V, B] {
            if let Ok(p) = Program::compile(text, kind, &lim()) {
                let _ = p.eval(1.0) + p.sum(&[0.9, 1.1]);
            }
        }
        let _ = extract_design(text);
    };
    const ALPHABET: &[u8] = b" \t\nvs_minax0123456789.eE+-*/^()<>=!&|,ifelsndot{}\"'[]:#";
    for _ in 0..3000 {
        let n = rng.random_range(0..60);
        let bytes: Vec<u8> = (0..n)
            .map(|_| {
                if rng.random_bool(0.9) {
                    ALPHABET[rng.random_range(0..ALPHABET.len())]
                } else {
                    rng.random()
                }
            })
            .collect();
        check(&String::from_utf8_lossy(&bytes));
    }
    const TOKENS: [&str; 32] = [
        "v", "s", "v_min", "s_max", "1", "0.5", "1e-3", "(", ")", "(", ")", ",", "+", "-", "*",
        "/", "**", "^", "<", "<=", "==", "and", "or", "not", "!", "if", "else", "max", "min",
        "clamp", "ln", "math.exp",
    ];
    for _ in 0..5000 {
        let n = rng.random_range(0..25);
        let soup: Vec<&str> = (0..n)
            .map(|_| TOKENS[rng.random_range(0..TOKENS.len())])
            .collect();
        check(&soup.join(if rng.random_bool(0.5) { " " } else { "" }));
    }
    let answer = format!(
        "{{\"voltage_penalty\": {{\"formula\": \"{}\"}}",
        "(".repeat(5000)
    );
    check(&answer);
}
