//! Tolerant reading of OCR output: "this line looks like G-code, with these likely
//! corrections". Characters that OCR confuses (O/0, I/1, l/1, S/5, B/8, Z/2, G/6) are tried in
//! the other reading; every candidate that parses is scored for plausibility (known G and M
//! codes, one code per modal group, no repeated axis words, the line's own spacing style, names
//! that look like names) less a cost per correction, and the best one is returned.

use super::ast::{Block, Expr, Item, OName, Param};
use super::modal::{Code, block_modal, m_known};
use super::parse::parse_block;
use serde::Serialize;

/// Pairs of characters that OCR confuses, read both ways (the list plus G/6 and `,`
/// for `.`). The first character is the one a G-code line is more likely to hold in a letter
/// position.
pub const CONFUSIONS: &[(char, char)] = &[
    ('O', '0'),
    ('o', '0'),
    ('I', '1'),
    ('l', '1'),
    ('S', '5'),
    ('s', '5'),
    ('B', '8'),
    ('Z', '2'),
    ('z', '2'),
    ('G', '6'),
];

/// One character changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Fix {
    /// 1-based column in the input line.
    pub column: usize,
    /// What OCR read.
    pub from: char,
    /// What the line most likely says.
    pub to: char,
}

/// A line read as G-code.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Repair {
    /// The corrected text (the input when nothing was changed).
    pub text: String,
    /// The parsed block.
    pub block: Block,
    /// The corrections, in column order (empty when the line parsed as it was).
    pub fixes: Vec<Fix>,
    /// How likely this reading is, 0..=1: the share of the best candidate among all readings
    /// that parse, discounted per correction.
    pub score: f32,
}

/// Options of the tolerant reader.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TolerantOptions {
    /// Most corrections tried in one line.
    pub max_fixes: usize,
    /// Cost of one correction (in the same units as the penalties).
    pub fix_cost: f32,
    /// Penalty for an unknown G or M code.
    pub unknown_code: f32,
    /// Penalty for two codes of one modal group, or a repeated axis word.
    pub conflict: f32,
    /// Penalty for a word glued to the previous one in a line that otherwise spaces its words.
    pub glued: f32,
    /// Penalty for a letter spaced from its value (`X 1`) in a block of several items.
    pub spaced_value: f32,
    /// Penalty for a rarely used word letter (`L`), so that `1` reads as `I` before `l`.
    pub rare_letter: f32,
    /// Penalty for a digit where a name (`#<...>`, `o<...>`) reads as letters.
    pub odd_name: f32,
    /// Penalty per change between letters and digits inside a name (breaks ties towards
    /// names that read as words).
    pub mixed_name: f32,
}

impl Default for TolerantOptions {
    fn default() -> Self {
        Self {
            max_fixes: 2,
            fix_cost: 1.0,
            unknown_code: 2.5,
            conflict: 2.5,
            glued: 1.5,
            spaced_value: 0.5,
            rare_letter: 0.3,
            odd_name: 1.5,
            mixed_name: 0.25,
        }
    }
}

/// The characters OCR confuses `c` with (the other side of each [`CONFUSIONS`] pair).
pub fn look_alikes(c: char) -> impl Iterator<Item = char> {
    CONFUSIONS.iter().filter_map(move |&(a, b)| {
        if a == c {
            Some(b)
        } else if b == c {
            Some(a)
        } else {
            None
        }
    })
}

/// Byte offsets of the characters that could be confusions, outside comments.
fn suspects(line: &str) -> Vec<(usize, char)> {
    let mut out = Vec::new();
    let mut in_paren = false;
    for (i, c) in line.char_indices() {
        match c {
            '(' if !in_paren => in_paren = true,
            ')' if in_paren => in_paren = false,
            ';' if !in_paren => break,
            _ if !in_paren && look_alikes(c).next().is_some() => out.push((i, c)),
            _ => {}
        }
    }
    out
}

/// How implausible a parsed line is (0 = nothing odd).
fn penalty(text: &str, b: &Block, o: &TolerantOptions) -> f32 {
    let mut p = 0.0;
    match block_modal(b) {
        Ok(m) => {
            p += o.unknown_code * m.unknown_g.len() as f32;
            p += o.unknown_code * m.m_codes.iter().filter(|c| !m_known(**c)).count() as f32;
        }
        Err(_) => p += o.conflict,
    }
    // Repeated letters other than G and M (LinuxCNC rejects them).
    p += o.conflict * b.repeated_letters() as f32;
    // Integer-only words with fractions (N, M, T, O) and G codes with two decimals.
    for w in b.words() {
        if let Some(v) = w.value.literal() {
            let bad = match w.letter {
                'N' | 'T' => v.fract() != 0.0 || v < 0.0,
                'G' | 'M' => Code::from_value(v).is_none(),
                _ => false,
            };
            if bad {
                p += o.unknown_code;
            }
        }
    }
    // Spacing style: a word glued to the one before it in a line that spaces its words, a word
    // glued after a number that ends in `.`, a letter spaced from its value.
    let bytes = text.as_bytes();
    let (mut spaced, mut glued, mut after_dot) = (0, 0, 0);
    for (idx, item) in b.items.iter().enumerate() {
        if matches!(item, Item::Comment(_)) {
            continue;
        }
        let col = b.columns.get(idx).copied().unwrap_or(0);
        let at = text
            .char_indices()
            .nth(col.saturating_sub(1))
            .map_or(0, |(i, _)| i);
        if let Item::Word(_) = item
            && matches!(bytes.get(at + 1), Some(b' ' | b'\t'))
            && b.items.len() > 1
        {
            p += o.spaced_value;
        }
        if idx == 0 {
            continue;
        }
        match at.checked_sub(1).and_then(|i| bytes.get(i)) {
            Some(b' ' | b'\t') => spaced += 1,
            Some(b'.') => {
                glued += 1;
                after_dot += 1;
            }
            _ => glued += 1,
        }
    }
    if spaced > 0 {
        p += o.glued * glued as f32;
    }
    p += o.glued * after_dot as f32;
    p += o.rare_letter * b.words().filter(|w| w.letter == 'L').count() as f32;
    for name in names(b) {
        if odd_name(name) {
            p += o.odd_name;
        }
        p += o.mixed_name * transitions(name) as f32;
    }
    p
}

/// A name that reads oddly: a part of it (between `_`, `:` and `.`) starts with a digit but
/// holds letters (`0utside`), has a confusable digit inside a word (`pr0be`; not `x2i`) or
/// against a run of at least four letters (`radiu5`, `fina1_a`), or is all digits but for one confusable letter (`15o`, `i30`).
fn odd_name(name: &str) -> bool {
    let confusable_digit = |ch: char| matches!(ch, '0' | '1' | '2' | '5' | '6' | '8');
    name.split(['_', ':', '.']).any(|part| {
        let c: Vec<char> = part.chars().collect();
        let letters = c.iter().filter(|ch| ch.is_ascii_alphabetic()).count();
        let digits = c.iter().filter(|ch| ch.is_ascii_digit()).count();
        let starts_with_digit = c.first().is_some_and(|ch| ch.is_ascii_digit()) && letters > 0;
        let run = |range: &mut dyn Iterator<Item = usize>| {
            range.take_while(|&j| c[j].is_ascii_alphabetic()).count()
        };
        let against_word = (0..c.len()).any(|i| {
            let (l, r) = (run(&mut (0..i).rev()), run(&mut (i + 1..c.len())));
            confusable_digit(c[i]) && ((l >= 1 && r >= 1 && l + r >= 3) || l >= 4 || r >= 4)
        });
        let lone_letter = letters == 1
            && digits >= 2
            && c.iter()
                .any(|ch| look_alikes(*ch).any(|a| a.is_ascii_digit()));
        starts_with_digit || against_word || lone_letter
    })
}

/// Changes between a letter and a digit, inside each `_`/`:`-separated part of a name.
fn transitions(name: &str) -> usize {
    name.as_bytes()
        .windows(2)
        .filter(|w| {
            (w[0].is_ascii_alphabetic() && w[1].is_ascii_digit())
                || (w[0].is_ascii_digit() && w[1].is_ascii_alphabetic())
        })
        .count()
}

fn names(b: &Block) -> Vec<&str> {
    fn expr<'a>(e: &'a Expr, out: &mut Vec<&'a str>) {
        match e {
            Expr::Number(_) => {}
            Expr::Param(p) => param(p, out),
            Expr::Group(x) | Expr::Neg(x) | Expr::Func(_, x) => expr(x, out),
            Expr::Atan(a, b) | Expr::Binary(_, a, b) => {
                expr(a, out);
                expr(b, out);
            }
        }
    }
    fn param<'a>(p: &'a Param, out: &mut Vec<&'a str>) {
        match p {
            Param::Named(n) => out.push(n),
            Param::Numbered(e) => expr(e, out),
        }
    }
    let mut out = Vec::new();
    for i in &b.items {
        match i {
            Item::Word(w) => expr(&w.value, &mut out),
            Item::Assign { param: p, value } => {
                param(p, &mut out);
                expr(value, &mut out);
            }
            Item::OWord(o) => {
                if let OName::Named(n) = &o.name {
                    out.push(n);
                }
                for a in &o.args {
                    expr(a, &mut out);
                }
            }
            _ => {}
        }
    }
    out
}

struct Candidate {
    text: String,
    block: Block,
    fixes: Vec<Fix>,
    value: f32,
}

/// Reads `line` as G-code with the default options; `None` when no reading with at most two
/// corrections parses.
pub fn repair(line: &str) -> Option<Repair> {
    repair_with(line, &TolerantOptions::default())
}

/// Reads `line` as G-code; `None` when no reading with at most `max_fixes` corrections parses.
pub fn repair_with(line: &str, o: &TolerantOptions) -> Option<Repair> {
    let sus = suspects(line);
    let mut cands: Vec<Candidate> = Vec::new();
    // A letter put in takes the case most of the line's letters have.
    let upper = line.chars().filter(char::is_ascii_uppercase).count();
    let lower = line.chars().filter(char::is_ascii_lowercase).count();
    let case_cost = |f: &Fix| {
        let wrong = (f.to.is_ascii_lowercase() && upper >= lower)
            || (f.to.is_ascii_uppercase() && lower > upper);
        if wrong { 0.01 } else { 0.0 }
    };
    let try_text = |text: String, fixes: Vec<Fix>, cands: &mut Vec<Candidate>| {
        if let Ok(block) = parse_block(&text, 1) {
            let value = -penalty(&text, &block, o)
                - fixes.iter().map(|f| o.fix_cost + case_cost(f)).sum::<f32>();
            cands.push(Candidate {
                text,
                block,
                fixes,
                value,
            });
        }
    };
    try_text(line.to_string(), Vec::new(), &mut cands);
    if cands.first().is_some_and(|c| c.value == 0.0) {
        let c = cands.remove(0);
        return Some(Repair {
            text: c.text,
            block: c.block,
            fixes: c.fixes,
            score: 1.0,
        });
    }
    let column = |byte: usize| line[..byte].chars().count() + 1;
    let flip = |text: &mut String, at: usize, from: char, to: char| {
        text.replace_range(at..at + from.len_utf8(), to.encode_utf8(&mut [0; 4]));
    };
    // Every single correction; pairs only when no single one gives a clean reading.
    for &(at, c) in &sus {
        for to in look_alikes(c) {
            let mut t = line.to_string();
            flip(&mut t, at, c, to);
            try_text(
                t,
                vec![Fix {
                    column: column(at),
                    from: c,
                    to,
                }],
                &mut cands,
            );
        }
    }
    let best_single = cands
        .iter()
        .map(|c| c.value)
        .fold(f32::NEG_INFINITY, f32::max);
    if o.max_fixes >= 2 && best_single < -o.fix_cost {
        for (k, &(a, ca)) in sus.iter().enumerate() {
            for &(b, cb) in &sus[k + 1..] {
                for ta in look_alikes(ca) {
                    for tb in look_alikes(cb) {
                        let mut t = line.to_string();
                        // Replace the later one first so the earlier offset stays valid.
                        flip(&mut t, b, cb, tb);
                        flip(&mut t, a, ca, ta);
                        let fixes = vec![
                            Fix {
                                column: column(a),
                                from: ca,
                                to: ta,
                            },
                            Fix {
                                column: column(b),
                                from: cb,
                                to: tb,
                            },
                        ];
                        try_text(t, fixes, &mut cands);
                    }
                }
            }
        }
    }
    let best = cands
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.value.total_cmp(&b.1.value))
        .map(|(i, _)| i)?;
    let top = cands[best].value;
    let total: f32 = cands.iter().map(|c| (c.value - top).exp()).sum();
    let c = cands.swap_remove(best);
    let discount = 0.9f32.powi(c.fixes.len() as i32);
    Some(Repair {
        score: (discount / total).clamp(0.0, 1.0),
        text: c.text,
        block: c.block,
        fixes: c.fixes,
    })
}
