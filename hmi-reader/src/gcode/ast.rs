//! The syntax tree of a G-code program: blocks of words, parameters, expressions, comments and
//! O-word control flow, as RS274/NGC (LinuxCNC), Fanuc and Haas write them.
//!
//! Letters are stored upper-case and names lower-case (RS274/NGC is case-insensitive outside
//! comments); comment text is kept as written.

use serde::Serialize;

/// A parsed program: one [`Block`] per source line.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Program {
    /// The blocks, in source order (blank lines are blocks with no items).
    pub blocks: Vec<Block>,
}

/// One line of a program.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Block {
    /// 1-based line in the source.
    pub line: usize,
    /// The line starts with `/` (skipped when block delete is on).
    pub block_delete: bool,
    /// The line is a `%` tape mark.
    pub tape_mark: bool,
    /// What the line holds, in order.
    pub items: Vec<Item>,
    /// 1-based column of each item (parallel to `items`; not part of equality).
    #[serde(skip)]
    pub columns: Vec<usize>,
}

impl PartialEq for Block {
    /// Blocks are equal when they say the same thing; line and column positions are ignored.
    fn eq(&self, other: &Self) -> bool {
        self.block_delete == other.block_delete
            && self.tape_mark == other.tape_mark
            && self.items == other.items
    }
}

impl Block {
    /// The words of the block (letters with values), in order.
    pub fn words(&self) -> impl Iterator<Item = &Word> {
        self.items.iter().filter_map(|i| match i {
            Item::Word(w) => Some(w),
            _ => None,
        })
    }

    /// The value of the block's `N` word when it is a literal integer.
    pub fn line_number(&self) -> Option<u64> {
        self.words()
            .find(|w| w.letter == 'N')
            .and_then(|w| w.value.literal())
            .filter(|v| *v >= 0.0 && v.fract() == 0.0)
            .map(|v| v as u64)
    }

    /// How many of the block's words repeat a letter an earlier word has, G and M aside
    /// (`X1 X2`): LinuxCNC refuses such a block ("Multiple x words on one line" and its kin,
    /// one error per letter, NCE_MULTIPLE_X_WORDS_ON_ONE_LINE and so on in `rs274ngc_errors.cc`).
    pub fn repeated_letters(&self) -> usize {
        let mut seen: Vec<char> = Vec::new();
        let mut repeats = 0;
        for w in self.words().filter(|w| !matches!(w.letter, 'G' | 'M')) {
            if seen.contains(&w.letter) {
                repeats += 1;
            }
            seen.push(w.letter);
        }
        repeats
    }

    /// Whether the block has nothing but comments (or nothing at all).
    pub fn is_empty(&self) -> bool {
        !self.tape_mark && self.items.iter().all(|i| matches!(i, Item::Comment(_)))
    }
}

/// One thing on a line.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Item {
    /// A letter with a value (`G1`, `X-1.5`, `F[#1*2]`).
    Word(Word),
    /// A parameter assignment (`#1=2`, `#<depth>=[#1/2]`).
    Assign {
        /// The parameter written.
        param: Param,
        /// The value.
        value: Expr,
    },
    /// An O-word with a control keyword (`o100 sub`, `o<loop> while [#1 LT 3]`).
    OWord(OWord),
    /// A Fanuc/Haas program number (`O1234`), written alone at the start of a program.
    ProgramNumber {
        /// The number.
        number: u64,
    },
    /// A Fanuc/Haas custom macro statement (`IF [...] GOTO 10`, `WHILE [...] DO1`, `END1`).
    Macro(Macro),
    /// A comment.
    Comment(Comment),
}

/// A letter and its value.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Word {
    /// The letter, upper-case (`G`, `X`, `N`, ...).
    pub letter: char,
    /// The value.
    pub value: Expr,
}

/// A comment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comment {
    /// The text between the delimiters, as written.
    pub text: String,
    /// `(...)` or `; ...`.
    pub style: CommentStyle,
}

/// How a comment is delimited.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CommentStyle {
    /// In parentheses.
    Paren,
    /// From `;` to the end of the line (on Fanuc screens a bare `;` is the end-of-block mark).
    Semicolon,
}

/// A parameter reference.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Param {
    /// A numbered parameter: `#` followed by a value (`#1`, `#[#2+1]`, `##3`).
    Numbered(Box<Expr>),
    /// A named parameter `#<name>` (lower-case, spaces removed).
    Named(String),
}

/// An O-word statement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OWord {
    /// The label.
    pub name: OName,
    /// The keyword.
    pub keyword: OKeyword,
    /// Letters written straight after the keyword, which LinuxCNC ignores (`callsub` reads as
    /// `call`); usually empty.
    #[serde(skip_serializing_if = "String::is_empty")]
    pub ignored: String,
    /// The bracketed values after the keyword: the arguments of `call`, the condition of
    /// `if`/`elseif`/`while`/`repeat`, the value of `return`/`endsub`.
    pub args: Vec<Expr>,
}

/// An O-word label.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OName {
    /// `o100`.
    Number(u64),
    /// `o<name>` (lower-case).
    Named(String),
}

/// The control keywords of O-words.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OKeyword {
    /// `sub`
    Sub,
    /// `endsub`
    Endsub,
    /// `call`
    Call,
    /// `return`
    Return,
    /// `if`
    If,
    /// `elseif`
    Elseif,
    /// `else`
    Else,
    /// `endif`
    Endif,
    /// `while`
    While,
    /// `endwhile`
    Endwhile,
    /// `do`
    Do,
    /// `repeat`
    Repeat,
    /// `endrepeat`
    Endrepeat,
    /// `break`
    Break,
    /// `continue`
    Continue,
}

impl OKeyword {
    /// Every keyword.
    pub const ALL: [OKeyword; 15] = [
        OKeyword::Sub,
        OKeyword::Endsub,
        OKeyword::Call,
        OKeyword::Return,
        OKeyword::If,
        OKeyword::Elseif,
        OKeyword::Else,
        OKeyword::Endif,
        OKeyword::While,
        OKeyword::Endwhile,
        OKeyword::Do,
        OKeyword::Repeat,
        OKeyword::Endrepeat,
        OKeyword::Break,
        OKeyword::Continue,
    ];

    /// The keyword as written (lower-case).
    pub fn as_str(self) -> &'static str {
        match self {
            OKeyword::Sub => "sub",
            OKeyword::Endsub => "endsub",
            OKeyword::Call => "call",
            OKeyword::Return => "return",
            OKeyword::If => "if",
            OKeyword::Elseif => "elseif",
            OKeyword::Else => "else",
            OKeyword::Endif => "endif",
            OKeyword::While => "while",
            OKeyword::Endwhile => "endwhile",
            OKeyword::Do => "do",
            OKeyword::Repeat => "repeat",
            OKeyword::Endrepeat => "endrepeat",
            OKeyword::Break => "break",
            OKeyword::Continue => "continue",
        }
    }

    /// How many bracketed values the keyword takes: (at least, at most).
    pub fn arity(self) -> (usize, usize) {
        match self {
            OKeyword::Call => (0, usize::MAX),
            OKeyword::Return | OKeyword::Endsub => (0, 1),
            OKeyword::If | OKeyword::Elseif | OKeyword::While | OKeyword::Repeat => (1, 1),
            _ => (0, 0),
        }
    }
}

/// A Fanuc/Haas custom macro (macro B) statement.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "statement", rename_all = "snake_case")]
pub enum Macro {
    /// `GOTO n`
    Goto {
        /// The target sequence number.
        target: Expr,
    },
    /// `IF [cond] GOTO n`
    IfGoto {
        /// The condition.
        condition: Expr,
        /// The target sequence number.
        target: Expr,
    },
    /// `IF [cond] THEN #i=value`
    IfThen {
        /// The condition.
        condition: Expr,
        /// The parameter written.
        param: Param,
        /// The value.
        value: Expr,
    },
    /// `WHILE [cond] DOm`
    While {
        /// The condition.
        condition: Expr,
        /// The loop label (1..3 on Fanuc).
        label: u32,
    },
    /// `DOm` without a condition (an endless loop).
    Do {
        /// The loop label.
        label: u32,
    },
    /// `ENDm`
    End {
        /// The loop label.
        label: u32,
    },
}

/// An expression (a word's value, a parameter's index, a condition).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "expr", content = "of", rename_all = "snake_case")]
pub enum Expr {
    /// A number.
    Number(f64),
    /// A parameter's value.
    Param(Param),
    /// `[ ... ]`
    Group(Box<Expr>),
    /// Unary minus of a non-literal (`-#1`, `-[...]`).
    Neg(Box<Expr>),
    /// A function of a bracketed argument (`SIN[...]`, `EXISTS[#<x>]`).
    Func(Func, Box<Expr>),
    /// `ATAN[y]/[x]`.
    Atan(Box<Expr>, Box<Expr>),
    /// A binary operation (only inside brackets).
    Binary(BinOp, Box<Expr>, Box<Expr>),
}

impl Expr {
    /// The value when the expression is a literal number.
    pub fn literal(&self) -> Option<f64> {
        match self {
            Expr::Number(v) => Some(*v),
            _ => None,
        }
    }
}

/// Functions of one argument.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
#[allow(missing_docs)]
pub enum Func {
    Abs,
    Acos,
    Asin,
    Cos,
    Exp,
    Fix,
    Fup,
    Ln,
    Round,
    Sin,
    Sqrt,
    Tan,
    Exists,
}

impl Func {
    /// Every function.
    pub const ALL: [Func; 13] = [
        Func::Abs,
        Func::Acos,
        Func::Asin,
        Func::Cos,
        Func::Exp,
        Func::Fix,
        Func::Fup,
        Func::Ln,
        Func::Round,
        Func::Sin,
        Func::Sqrt,
        Func::Tan,
        Func::Exists,
    ];

    /// The name as written (upper-case).
    pub fn as_str(self) -> &'static str {
        match self {
            Func::Abs => "ABS",
            Func::Acos => "ACOS",
            Func::Asin => "ASIN",
            Func::Cos => "COS",
            Func::Exp => "EXP",
            Func::Fix => "FIX",
            Func::Fup => "FUP",
            Func::Ln => "LN",
            Func::Round => "ROUND",
            Func::Sin => "SIN",
            Func::Sqrt => "SQRT",
            Func::Tan => "TAN",
            Func::Exists => "EXISTS",
        }
    }
}

/// Binary operators, by precedence group (RS274/NGC: power, then multiplicative, additive,
/// relational, logical).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
#[allow(missing_docs)]
pub enum BinOp {
    Pow,
    Mul,
    Div,
    Mod,
    Add,
    Sub,
    Eq,
    Ne,
    Gt,
    Ge,
    Lt,
    Le,
    And,
    Or,
    Xor,
}

impl BinOp {
    /// Every operator.
    pub const ALL: [BinOp; 15] = [
        BinOp::Pow,
        BinOp::Mul,
        BinOp::Div,
        BinOp::Mod,
        BinOp::Add,
        BinOp::Sub,
        BinOp::Eq,
        BinOp::Ne,
        BinOp::Gt,
        BinOp::Ge,
        BinOp::Lt,
        BinOp::Le,
        BinOp::And,
        BinOp::Or,
        BinOp::Xor,
    ];

    /// The operator as written.
    pub fn as_str(self) -> &'static str {
        match self {
            BinOp::Pow => "**",
            BinOp::Mul => "*",
            BinOp::Div => "/",
            BinOp::Mod => "MOD",
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Eq => "EQ",
            BinOp::Ne => "NE",
            BinOp::Gt => "GT",
            BinOp::Ge => "GE",
            BinOp::Lt => "LT",
            BinOp::Le => "LE",
            BinOp::And => "AND",
            BinOp::Or => "OR",
            BinOp::Xor => "XOR",
        }
    }

    /// Binding strength: higher binds tighter.
    pub fn precedence(self) -> u8 {
        match self {
            BinOp::Pow => 5,
            BinOp::Mul | BinOp::Div | BinOp::Mod => 4,
            BinOp::Add | BinOp::Sub => 3,
            BinOp::Eq | BinOp::Ne | BinOp::Gt | BinOp::Ge | BinOp::Lt | BinOp::Le => 2,
            BinOp::And | BinOp::Or | BinOp::Xor => 1,
        }
    }
}
