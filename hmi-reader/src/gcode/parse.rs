//! The strict parser: one line at a time, byte by byte, no allocation beyond the tree.
//!
//! Whitespace between tokens is ignored (RS274/NGC ignores it everywhere outside comments) and
//! letters may be of either case.

use super::ast::{
    BinOp, Block, Comment, CommentStyle, Expr, Func, Item, Macro, OKeyword, OName, OWord, Param,
    Program, Word,
};
use super::error::GcodeError;

/// Parses a whole program; stops at the first error.
pub fn parse_program(src: &str) -> Result<Program, GcodeError> {
    let mut blocks = Vec::with_capacity(src.len() / 24 + 1);
    for (i, line) in src.lines().enumerate() {
        blocks.push(parse_block(line, i + 1)?);
    }
    Ok(Program { blocks })
}

/// Parses a program and collects every line's error instead of stopping at the first.
pub fn parse_program_all(src: &str) -> (Program, Vec<GcodeError>) {
    let mut blocks = Vec::new();
    let mut errors = Vec::new();
    for (i, line) in src.lines().enumerate() {
        match parse_block(line, i + 1) {
            Ok(b) => blocks.push(b),
            Err(e) => errors.push(e),
        }
    }
    (Program { blocks }, errors)
}

/// Parses one line. `line` is the 1-based line number used in errors and in the block.
pub fn parse_block(text: &str, line: usize) -> Result<Block, GcodeError> {
    Parser {
        s: text.as_bytes(),
        text,
        i: 0,
        line,
    }
    .block()
}

const WORD_LETTERS: &[u8] = b"ABCDEFGHIJKLMNPQRSTUVWXYZ";

struct Parser<'a> {
    s: &'a [u8],
    text: &'a str,
    i: usize,
    line: usize,
}

impl<'a> Parser<'a> {
    fn err(&self, at: usize, message: String, hint: &'static str) -> GcodeError {
        let column = self
            .text
            .get(..at.min(self.text.len()))
            .map_or(at, |p| p.chars().count())
            + 1;
        GcodeError {
            line: self.line,
            column,
            message,
            hint,
        }
    }

    fn found(&self) -> String {
        let rest = self.text.get(self.i..).unwrap_or("");
        match rest.trim_start_matches([' ', '\t', '\r']).chars().next() {
            Some(c) => format!("`{c}`"),
            None => "the end of the line".to_string(),
        }
    }

    fn ws(&mut self) {
        while self.i < self.s.len() && matches!(self.s[self.i], b' ' | b'\t' | b'\r') {
            self.i += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.s.get(self.i).copied()
    }

    fn peek_upper(&mut self) -> Option<u8> {
        self.peek().map(|b| b.to_ascii_uppercase())
    }

    /// Whether the next letters (ignoring case and whitespace) spell `kw`; consumes them if so.
    fn keyword(&mut self, kw: &str) -> bool {
        let save = self.i;
        for k in kw.bytes() {
            match self.peek() {
                Some(b) if b.eq_ignore_ascii_case(&k) => self.i += 1,
                _ => {
                    self.i = save;
                    return false;
                }
            }
        }
        true
    }

    fn block(mut self) -> Result<Block, GcodeError> {
        let mut b = Block {
            line: self.line,
            ..Block::default()
        };
        if self.peek() == Some(b'%') {
            self.i += 1;
            b.tape_mark = true;
        }
        if !b.tape_mark && self.peek() == Some(b'/') {
            self.i += 1;
            b.block_delete = true;
            // Fanuc's numbered block deletes `/1`..`/9`.
            if let Some(d) = self.peek()
                && d.is_ascii_digit()
                && self
                    .s
                    .get(self.i + 1)
                    .is_some_and(|n| n.is_ascii_alphabetic() || *n == b' ')
            {
                self.i += 1;
            }
        }
        while let Some(c) = self.peek() {
            let start = self.i;
            let item = match c {
                b'(' => self.paren_comment()?,
                b';' => {
                    let text = self.text.get(self.i + 1..).unwrap_or("").to_string();
                    self.i = self.s.len();
                    Item::Comment(Comment {
                        text,
                        style: CommentStyle::Semicolon,
                    })
                }
                _ if b.tape_mark => {
                    return Err(self.err(
                        start,
                        format!("{} after the `%` tape mark", self.found()),
                        "a `%` line holds only the mark and a comment",
                    ));
                }
                b'#' => {
                    self.i += 1;
                    let param = self.param_after_hash()?;
                    if self.peek() != Some(b'=') {
                        return Err(self.err(
                            self.i,
                            format!("expected `=` after the parameter, found {}", self.found()),
                            "a parameter at the start of an item is an assignment: #1=2.5",
                        ));
                    }
                    self.i += 1;
                    let value = self.assigned()?;
                    Item::Assign { param, value }
                }
                _ if c.eq_ignore_ascii_case(&b'o') => self.oword(b.items.is_empty())?,
                // LinuxCNC: `$` selects a spindle, `@` and `^` are polar radius and angle.
                b'$' | b'@' | b'^' => {
                    self.i += 1;
                    let value = self.value()?;
                    Item::Word(Word {
                        letter: c as char,
                        value,
                    })
                }
                _ if c.is_ascii_alphabetic() => self.word_or_macro()?,
                _ => {
                    return Err(self.err(
                        start,
                        format!("{} where a word was expected", self.found()),
                        "a block holds words (a letter and a value, like G1 or X2.5), #-assignments, O-words and comments",
                    ));
                }
            };
            b.items.push(item);
            b.columns
                .push(self.text.get(..start).map_or(start, |p| p.chars().count()) + 1);
        }
        Ok(b)
    }

    fn paren_comment(&mut self) -> Result<Item, GcodeError> {
        let open = self.i;
        self.i += 1;
        let from = self.i;
        while self.i < self.s.len() {
            match self.s[self.i] {
                b')' => {
                    let text = self.text.get(from..self.i).unwrap_or("").to_string();
                    self.i += 1;
                    return Ok(Item::Comment(Comment {
                        text,
                        style: CommentStyle::Paren,
                    }));
                }
                b'(' => {
                    return Err(self.err(
                        self.i,
                        "`(` inside a comment".into(),
                        "comments do not nest; close the first with `)`",
                    ));
                }
                _ => self.i += 1,
            }
        }
        Err(self.err(open, "comment not closed".into(), "add `)` at its end"))
    }

    fn word_or_macro(&mut self) -> Result<Item, GcodeError> {
        let start = self.i;
        let letter = self.s[self.i].to_ascii_uppercase();
        let next = self.s.get(self.i + 1).copied().unwrap_or(b' ');
        if next.is_ascii_alphabetic() {
            if let Some(m) = self.fanuc_macro()? {
                return Ok(Item::Macro(m));
            }
            self.i = start;
        }
        if !WORD_LETTERS.contains(&letter) {
            return Err(self.err(
                start,
                format!("`{}` is not a word letter", letter as char),
                "check the letter; O starts program numbers and O-words",
            ));
        }
        self.i += 1;
        if self.peek().is_none_or(|b| !value_start(b)) {
            return Err(self.err(
                self.i,
                format!("`{}` needs a value, found {}", letter as char, self.found()),
                "write a number, #parameter or [expression] after the letter, like G1 or X[#1*2]",
            ));
        }
        let value = self.value()?;
        Ok(Item::Word(Word {
            letter: letter as char,
            value,
        }))
    }

    fn fanuc_macro(&mut self) -> Result<Option<Macro>, GcodeError> {
        if self.keyword("GOTO") {
            return Ok(Some(Macro::Goto {
                target: self.value()?,
            }));
        }
        if self.keyword("IF") {
            let condition = self.bracketed()?;
            if self.keyword("GOTO") {
                return Ok(Some(Macro::IfGoto {
                    condition,
                    target: self.value()?,
                }));
            }
            if self.keyword("THEN") {
                if self.peek() != Some(b'#') {
                    return Err(self.err(
                        self.i,
                        format!("expected `#` after THEN, found {}", self.found()),
                        "IF [cond] THEN #1=value",
                    ));
                }
                self.i += 1;
                let param = self.param_after_hash()?;
                if self.peek() != Some(b'=') {
                    return Err(self.err(
                        self.i,
                        format!("expected `=`, found {}", self.found()),
                        "IF [cond] THEN #1=value",
                    ));
                }
                self.i += 1;
                let value = self.assigned()?;
                return Ok(Some(Macro::IfThen {
                    condition,
                    param,
                    value,
                }));
            }
            return Err(self.err(
                self.i,
                format!("expected GOTO or THEN, found {}", self.found()),
                "IF [cond] GOTO n or IF [cond] THEN #1=value",
            ));
        }
        if self.keyword("WHILE") {
            let condition = self.bracketed()?;
            if !self.keyword("DO") {
                return Err(self.err(
                    self.i,
                    format!("expected DO after the condition, found {}", self.found()),
                    "WHILE [cond] DO1",
                ));
            }
            let label = self.label()?;
            return Ok(Some(Macro::While { condition, label }));
        }
        let save = self.i;
        if self.keyword("DO") && self.peek().is_some_and(|b| b.is_ascii_digit()) {
            return Ok(Some(Macro::Do {
                label: self.label()?,
            }));
        }
        self.i = save;
        if self.keyword("END") && self.peek().is_some_and(|b| b.is_ascii_digit()) {
            return Ok(Some(Macro::End {
                label: self.label()?,
            }));
        }
        self.i = save;
        Ok(None)
    }

    fn label(&mut self) -> Result<u32, GcodeError> {
        let at = self.i;
        match self.unsigned()? {
            Some(v) if v <= u64::from(u32::MAX) => Ok(v as u32),
            _ => Err(self.err(
                at,
                format!("expected a loop label, found {}", self.found()),
                "DO and END take a small integer, like DO1 and END1",
            )),
        }
    }

    fn unsigned(&mut self) -> Result<Option<u64>, GcodeError> {
        self.ws();
        let from = self.i;
        while self.i < self.s.len() && self.s[self.i].is_ascii_digit() {
            self.i += 1;
        }
        if self.i == from {
            return Ok(None);
        }
        self.text[from..self.i]
            .parse()
            .map(Some)
            .map_err(|_| self.err(from, "number too large".into(), "use at most 19 digits"))
    }

    fn oword(&mut self, first: bool) -> Result<Item, GcodeError> {
        let start = self.i;
        self.i += 1;
        let name = match self.peek() {
            Some(b'<') => OName::Named(self.angle_name()?),
            Some(b) if b.is_ascii_digit() => OName::Number(self.unsigned()?.unwrap_or_default()),
            _ => {
                return Err(self.err(
                    self.i,
                    format!("`O` needs a number or <name>, found {}", self.found()),
                    "write O1234 for a program number or o100 sub / o<name> call for control flow",
                ));
            }
        };
        self.ws();
        let kw_at = self.i;
        // Keywords match by prefix, longest first, as LinuxCNC reads them (`callsub` is `call`
        // followed by letters it ignores).
        let keyword = OKeyword::ALL
            .into_iter()
            .filter(|k| {
                let save = self.i;
                let ok = self.keyword(k.as_str());
                self.i = save;
                ok
            })
            .max_by_key(|k| k.as_str().len());
        let Some(keyword) = keyword else {
            // `O1234`, alone or followed by words (`O4654 N56866` on a Fanuc screen).
            let next_is_word = self.peek().is_none_or(|b| !b.is_ascii_alphabetic())
                || self
                    .peek()
                    .is_some_and(|b| WORD_LETTERS.contains(&b.to_ascii_uppercase()))
                    && {
                        let after = self.text.get(self.i + 1..).unwrap_or("").trim_start();
                        after
                            .bytes()
                            .next()
                            .is_some_and(|b| b.is_ascii_digit() || b"-+.#[".contains(&b))
                    };
            if let (OName::Number(n), true) = (&name, first)
                && next_is_word
            {
                return Ok(Item::ProgramNumber { number: *n });
            }
            return Err(self.err(
                kw_at,
                format!("expected an O-word keyword, found {}", self.found()),
                "use sub, endsub, call, return, if, elseif, else, endif, while, endwhile, do, repeat, endrepeat, break or continue",
            ));
        };
        self.keyword(keyword.as_str());
        let mut ignored = String::new();
        while let Some(b) = self.s.get(self.i).filter(|b| b.is_ascii_alphabetic()) {
            ignored.push(b.to_ascii_lowercase() as char);
            self.i += 1;
        }
        let mut args = Vec::new();
        while self.peek() == Some(b'[') {
            args.push(self.bracketed()?);
        }
        let (lo, hi) = keyword.arity();
        if args.len() < lo || args.len() > hi {
            return Err(self.err(
                start,
                format!(
                    "`{}` takes {} bracketed value(s), found {}",
                    keyword.as_str(),
                    if lo == hi {
                        lo.to_string()
                    } else {
                        format!("{lo} or {hi}")
                    },
                    args.len()
                ),
                "conditions and values go in brackets: o100 if [#1 GT 0]",
            ));
        }
        Ok(Item::OWord(OWord {
            name,
            keyword,
            ignored,
            args,
        }))
    }

    fn angle_name(&mut self) -> Result<String, GcodeError> {
        let open = self.i;
        self.i += 1;
        let mut name = String::new();
        while self.i < self.s.len() {
            let b = self.s[self.i];
            self.i += 1;
            match b {
                b'>' => {
                    if name.is_empty() {
                        return Err(self.err(
                            open,
                            "empty name `<>`".into(),
                            "write a name between the angle brackets",
                        ));
                    }
                    return Ok(name);
                }
                b' ' | b'\t' => {}
                _ => name.push(b.to_ascii_lowercase() as char),
            }
        }
        Err(self.err(open, "name not closed".into(), "end the name with `>`"))
    }

    fn param_after_hash(&mut self) -> Result<Param, GcodeError> {
        match self.peek() {
            Some(b'<') => Ok(Param::Named(self.angle_name()?)),
            Some(b) if value_start(b) => Ok(Param::Numbered(Box::new(self.value()?))),
            _ => Err(self.err(
                self.i,
                format!("`#` needs a number or <name>, found {}", self.found()),
                "write #1, #<name> or #[expression]",
            )),
        }
    }

    /// The value of an assignment: Fanuc and Haas allow an expression without brackets
    /// (`#2=#2+1`); LinuxCNC writes a bracketed one, which is the same thing here.
    fn assigned(&mut self) -> Result<Expr, GcodeError> {
        self.expr(0)
    }

    /// A word's value: a signed number, a parameter, a bracketed expression, a function.
    fn value(&mut self) -> Result<Expr, GcodeError> {
        let Some(c) = self.peek() else {
            return Err(self.err(
                self.i,
                "expected a value, found the end of the line".into(),
                "write a number, #parameter or [expression]",
            ));
        };
        match c {
            b'-' | b'+' => {
                self.i += 1;
                let neg = c == b'-';
                match self.peek() {
                    Some(d) if d.is_ascii_digit() || d == b'.' => {
                        let v = self.number()?;
                        Ok(Expr::Number(if neg { -v } else { v }))
                    }
                    _ => {
                        let inner = self.value()?;
                        Ok(if neg {
                            Expr::Neg(Box::new(inner))
                        } else {
                            inner
                        })
                    }
                }
            }
            b'0'..=b'9' | b'.' => Ok(Expr::Number(self.number()?)),
            b'#' => {
                self.i += 1;
                Ok(Expr::Param(self.param_after_hash()?))
            }
            b'[' => Ok(Expr::Group(Box::new(self.bracketed()?))),
            c if c.is_ascii_alphabetic() => self.func(),
            _ => Err(self.err(
                self.i,
                format!("expected a value, found {}", self.found()),
                "write a number, #parameter or [expression]",
            )),
        }
    }

    fn number(&mut self) -> Result<f64, GcodeError> {
        self.ws();
        let from = self.i;
        let mut digits = 0;
        let mut int: u64 = 0;
        let mut dot = false;
        while self.i < self.s.len() {
            match self.s[self.i] {
                d @ b'0'..=b'9' => {
                    digits += 1;
                    if !dot && digits <= 18 {
                        int = int * 10 + u64::from(d - b'0');
                    }
                }
                b'.' if !dot => dot = true,
                _ => break,
            }
            self.i += 1;
        }
        if digits == 0 {
            return Err(self.err(
                from,
                "a number needs at least one digit".into(),
                "write 0.5 or .5, not a bare `.`",
            ));
        }
        if !dot && digits <= 18 {
            return Ok(int as f64);
        }
        self.text[from..self.i].parse().map_err(|_| {
            self.err(
                from,
                "not a number".into(),
                "write digits with at most one decimal point",
            )
        })
    }

    fn func(&mut self) -> Result<Expr, GcodeError> {
        let at = self.i;
        if self.keyword("ATAN") {
            let y = self.bracketed()?;
            if self.peek() != Some(b'/') {
                return Err(self.err(
                    self.i,
                    format!("expected `/` after ATAN[y], found {}", self.found()),
                    "ATAN takes two values: ATAN[y]/[x]",
                ));
            }
            self.i += 1;
            let x = self.bracketed()?;
            return Ok(Expr::Atan(Box::new(y), Box::new(x)));
        }
        // Longest name first (ACOS before COS is not an issue, but ASIN/SIN, EXP/EXISTS are).
        let mut best: Option<Func> = None;
        for f in Func::ALL {
            let save = self.i;
            if self.keyword(f.as_str()) && self.peek() == Some(b'[') {
                self.i = save;
                if best.is_none_or(|b| f.as_str().len() > b.as_str().len()) {
                    best = Some(f);
                }
            }
            self.i = save;
        }
        match best {
            Some(f) => {
                self.keyword(f.as_str());
                let arg = self.bracketed()?;
                Ok(Expr::Func(f, Box::new(arg)))
            }
            None => Err(self.err(at, format!("expected a value, found {}", self.found()), "functions are ABS ACOS ASIN ATAN COS EXP FIX FUP LN ROUND SIN SQRT TAN EXISTS, each followed by [ ]")),
        }
    }

    fn bracketed(&mut self) -> Result<Expr, GcodeError> {
        if self.peek() != Some(b'[') {
            return Err(self.err(
                self.i,
                format!("expected `[`, found {}", self.found()),
                "expressions go in square brackets: [#1 + 2]",
            ));
        }
        let open = self.i;
        self.i += 1;
        let e = self.expr(0)?;
        if self.peek() != Some(b']') {
            return Err(match self.peek() {
                None => self.err(
                    open,
                    "`[` not closed".into(),
                    "add `]` to close the expression",
                ),
                Some(_) => self.err(
                    self.i,
                    format!("expected an operator or `]`, found {}", self.found()),
                    "operators are + - * / ** MOD EQ NE GT GE LT LE AND OR XOR",
                ),
            });
        }
        self.i += 1;
        Ok(e)
    }

    /// Precedence climbing; all binary operators are left-associative.
    fn expr(&mut self, min_prec: u8) -> Result<Expr, GcodeError> {
        let mut lhs = self.value()?;
        while let Some(op) = self.peek_op() {
            if op.precedence() < min_prec.max(1) {
                break;
            }
            self.consume_op(op);
            let rhs = self.expr(op.precedence() + 1)?;
            lhs = Expr::Binary(op, Box::new(lhs), Box::new(rhs));
        }
        Ok(lhs)
    }

    fn peek_op(&mut self) -> Option<BinOp> {
        let c = self.peek_upper()?;
        let n = self.s.get(self.i + 1).map(|b| b.to_ascii_uppercase());
        let n2 = self.s.get(self.i + 2).map(|b| b.to_ascii_uppercase());
        Some(match (c, n, n2) {
            (b'*', Some(b'*'), _) => BinOp::Pow,
            (b'*', _, _) => BinOp::Mul,
            (b'/', _, _) => BinOp::Div,
            (b'+', _, _) => BinOp::Add,
            (b'-', _, _) => BinOp::Sub,
            (b'M', Some(b'O'), Some(b'D')) => BinOp::Mod,
            (b'E', Some(b'Q'), _) => BinOp::Eq,
            (b'N', Some(b'E'), _) => BinOp::Ne,
            (b'G', Some(b'T'), _) => BinOp::Gt,
            (b'G', Some(b'E'), _) => BinOp::Ge,
            (b'L', Some(b'T'), _) => BinOp::Lt,
            (b'L', Some(b'E'), _) => BinOp::Le,
            (b'A', Some(b'N'), Some(b'D')) => BinOp::And,
            (b'O', Some(b'R'), _) => BinOp::Or,
            (b'X', Some(b'O'), Some(b'R')) => BinOp::Xor,
            _ => return None,
        })
    }

    fn consume_op(&mut self, op: BinOp) {
        self.i += op.as_str().len();
    }
}

fn value_start(b: u8) -> bool {
    b.is_ascii_digit() || matches!(b, b'.' | b'-' | b'+' | b'#' | b'[') || b.is_ascii_alphabetic()
}
