//! Lexicon correction: expected words and phrases (status words, alarm texts, labels) replace
//! a recognised line or word when they are similar enough (Levenshtein and Jaro-Winkler,
//! seed 001 §2.3.2). Numbers are never "corrected" into words.

/// How a lexicon matches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LexiconOptions {
    /// Minimum normalised Levenshtein similarity (1 − distance / longer length).
    pub min_levenshtein: f64,
    /// Minimum Jaro-Winkler similarity.
    pub min_jaro_winkler: f64,
}

impl Default for LexiconOptions {
    fn default() -> Self {
        Self {
            min_levenshtein: 0.75,
            min_jaro_winkler: 0.9,
        }
    }
}

/// A list of expected phrases.
#[derive(Debug, Clone, Default)]
pub struct Lexicon {
    entries: Vec<String>,
    upper: Vec<String>,
    options: LexiconOptions,
}

/// A correction the lexicon made.
#[derive(Debug, Clone, PartialEq)]
pub struct Correction {
    /// The corrected text.
    pub text: String,
    /// Normalised Levenshtein similarity of the original to the entry.
    pub similarity: f64,
}

impl Lexicon {
    /// A lexicon of the given phrases (blank entries are dropped).
    pub fn new<I, S>(entries: I, options: LexiconOptions) -> Self
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let entries: Vec<String> = entries
            .into_iter()
            .map(Into::into)
            .map(|s| s.split_whitespace().collect::<Vec<_>>().join(" "))
            .filter(|s| !s.is_empty())
            .collect();
        let upper = entries.iter().map(|e| e.to_uppercase()).collect();
        Self {
            entries,
            upper,
            options,
        }
    }

    /// Reads one phrase per line (`#` starts a comment line).
    pub fn parse(text: &str, options: LexiconOptions) -> Self {
        Self::new(
            text.lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with('#')),
            options,
        )
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the lexicon is empty.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    fn best(&self, text: &str) -> Option<(usize, f64, f64)> {
        let t = text.to_uppercase();
        self.upper
            .iter()
            .enumerate()
            .map(|(i, e)| {
                (
                    i,
                    strsim::normalized_levenshtein(&t, e),
                    strsim::jaro_winkler(&t, e),
                )
            })
            .max_by(|a, b| (a.1 + a.2).total_cmp(&(b.1 + b.2)))
    }

    fn accept(&self, lev: f64, jw: f64) -> bool {
        lev >= self.options.min_levenshtein && jw >= self.options.min_jaro_winkler
    }

    /// Corrects a whole line to an entry, or else each word to a single-word entry. Returns
    /// `None` when nothing changed.
    pub fn correct(&self, text: &str) -> Option<Correction> {
        if self.is_empty() || text.trim().is_empty() || looks_numeric(text) {
            return None;
        }
        if let Some((i, lev, jw)) = self.best(text)
            && self.accept(lev, jw)
        {
            return (self.entries[i] != text).then(|| Correction {
                text: self.entries[i].clone(),
                similarity: lev,
            });
        }
        let mut changed = false;
        let mut min_sim = 1.0f64;
        let words: Vec<String> = text
            .split(' ')
            .map(|w| {
                if w.chars().count() < 3 || looks_numeric(w) {
                    return w.to_string();
                }
                match self.best(w) {
                    Some((i, lev, jw))
                        if self.accept(lev, jw) && !self.entries[i].contains(' ') =>
                    {
                        if self.entries[i] != w {
                            changed = true;
                            min_sim = min_sim.min(lev);
                        }
                        self.entries[i].clone()
                    }
                    _ => w.to_string(),
                }
            })
            .collect();
        changed.then(|| Correction {
            text: words.join(" "),
            similarity: min_sim,
        })
    }
}

/// Whether a token is mostly digits, signs and separators (a value, not a word).
fn looks_numeric(s: &str) -> bool {
    let n = s.chars().filter(|c| !c.is_whitespace()).count();
    let d = s
        .chars()
        .filter(|c| c.is_ascii_digit() || "+-.,:%".contains(*c))
        .count();
    n > 0 && d * 2 > n
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lex() -> Lexicon {
        Lexicon::new(
            ["FEED HOLD", "EMERGENCY STOP", "RESET", "ALARM"],
            LexiconOptions::default(),
        )
    }

    #[test]
    fn near_misses_are_corrected_and_far_ones_are_not() {
        let l = lex();
        assert_eq!(l.correct("FEED H0LD").unwrap().text, "FEED HOLD");
        assert_eq!(l.correct("EMERGENCV STOP").unwrap().text, "EMERGENCY STOP");
        assert_eq!(l.correct("RESFT now").unwrap().text, "RESET now");
        assert!(l.correct("SPINDLE").is_none());
        assert!(
            l.correct("FEED HOLD").is_none(),
            "an exact match changes nothing"
        );
    }

    #[test]
    fn numbers_stay_numbers() {
        let l = Lexicon::new(["1000"], LexiconOptions::default());
        assert!(l.correct("1001").is_none());
        assert!(lex().correct("-12.500").is_none());
    }

    #[test]
    fn parse_skips_comments_and_blanks() {
        let l = Lexicon::parse(
            "# status\nRESET\n\n  FEED   HOLD \n",
            LexiconOptions::default(),
        );
        assert_eq!(l.len(), 2);
        assert_eq!(l.correct("FEED HOLO").unwrap().text, "FEED HOLD");
    }
}
