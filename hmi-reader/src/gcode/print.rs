//! Writes a tree back as G-code. The output parses back to an equal tree
//! ([`super::parse_block`]); it is canonical (upper-case letters, one space between items), not
//! the source's spelling.

use super::ast::{Block, CommentStyle, Expr, Item, Macro, OName, OWord, Param, Program};
use std::fmt::{self, Display, Formatter, Write};

impl Display for Program {
    fn fmt(&self, f: &mut Formatter<'_>) -> fmt::Result {
        for b in &self.blocks {
            writeln!(f, "{b}")?;
        }
        Ok(())
    }
}

impl Display for Block {
    fn fmt(&self, f: &mut Formatter<'_>) -> fmt::Result {
        let mut sep = "";
        if self.tape_mark {
            f.write_char('%')?;
            sep = " ";
        }
        if self.block_delete {
            f.write_char('/')?;
        }
        for item in &self.items {
            f.write_str(sep)?;
            write!(f, "{item}")?;
            sep = " ";
        }
        Ok(())
    }
}

impl Display for Item {
    fn fmt(&self, f: &mut Formatter<'_>) -> fmt::Result {
        match self {
            Item::Word(w) => write!(f, "{}{}", w.letter, w.value),
            Item::Assign { param, value } => write!(f, "#{param}={value}"),
            Item::OWord(o) => write!(f, "{o}"),
            Item::ProgramNumber { number } => write!(f, "O{number}"),
            Item::Macro(m) => write!(f, "{m}"),
            Item::Comment(c) => match c.style {
                CommentStyle::Paren => write!(f, "({})", c.text),
                CommentStyle::Semicolon => write!(f, ";{}", c.text),
            },
        }
    }
}

impl Display for OWord {
    fn fmt(&self, f: &mut Formatter<'_>) -> fmt::Result {
        match &self.name {
            OName::Number(n) => write!(f, "o{n} {}", self.keyword.as_str())?,
            OName::Named(s) => write!(f, "o<{s}> {}", self.keyword.as_str())?,
        }
        f.write_str(&self.ignored)?;
        for a in &self.args {
            write!(f, " [{a}]")?;
        }
        Ok(())
    }
}

impl Display for Macro {
    fn fmt(&self, f: &mut Formatter<'_>) -> fmt::Result {
        match self {
            Macro::Goto { target } => write!(f, "GOTO {target}"),
            Macro::IfGoto { condition, target } => write!(f, "IF [{condition}] GOTO {target}"),
            Macro::IfThen {
                condition,
                param,
                value,
            } => write!(f, "IF [{condition}] THEN #{param}={value}"),
            Macro::While { condition, label } => write!(f, "WHILE [{condition}] DO{label}"),
            Macro::Do { label } => write!(f, "DO{label}"),
            Macro::End { label } => write!(f, "END{label}"),
        }
    }
}

/// Writes the part after `#`.
impl Display for Param {
    fn fmt(&self, f: &mut Formatter<'_>) -> fmt::Result {
        match self {
            Param::Numbered(e) => write!(f, "{e}"),
            Param::Named(s) => write!(f, "<{s}>"),
        }
    }
}

impl Display for Expr {
    fn fmt(&self, f: &mut Formatter<'_>) -> fmt::Result {
        match self {
            Expr::Number(v) => write!(f, "{v}"),
            Expr::Param(p) => write!(f, "#{p}"),
            Expr::Group(e) => write!(f, "[{e}]"),
            Expr::Neg(e) => write!(f, "-{e}"),
            Expr::Func(func, e) => write!(f, "{}[{e}]", func.as_str()),
            Expr::Atan(y, x) => write!(f, "ATAN[{y}]/[{x}]"),
            Expr::Binary(op, a, b) => {
                let word = op.as_str().as_bytes()[0].is_ascii_alphabetic();
                if word {
                    write!(f, "{a} {} {b}", op.as_str())
                } else {
                    write!(f, "{a}{}{b}", op.as_str())
                }
            }
        }
    }
}
