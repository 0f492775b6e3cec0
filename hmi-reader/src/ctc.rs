//! CTC decoding of the recogniser's per-frame probabilities: greedy (best path) and prefix beam
//! search. Class 0 is the blank; class `i + 1` is the alphabet's `i`-th character.

/// Per-frame class probabilities, `frames × classes`, row-major.
#[derive(Debug, Clone, Copy)]
pub struct Probs<'a> {
    /// The probabilities (each row sums to one).
    pub data: &'a [f32],
    /// Number of classes per frame (alphabet + blank).
    pub classes: usize,
}

impl Probs<'_> {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.data.len().checked_div(self.classes).unwrap_or(0)
    }
    fn row(&self, t: usize) -> &[f32] {
        &self.data[t * self.classes..(t + 1) * self.classes]
    }
}

/// A decoded character: class index (≥ 1), confidence, and the frames it spans.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodedChar {
    /// Class index (1-based into the alphabet).
    pub class: usize,
    /// Probability of the character at its most confident frame.
    pub confidence: f32,
    /// First frame.
    pub start: usize,
    /// Last frame (inclusive).
    pub end: usize,
}

/// Best-path decoding: argmax per frame, repeats collapsed, blanks dropped.
pub fn greedy(p: Probs<'_>) -> Vec<DecodedChar> {
    let mut out: Vec<DecodedChar> = Vec::new();
    let mut prev = 0usize;
    for t in 0..p.frames() {
        let row = p.row(t);
        let (k, &v) = row
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap_or((0, &0.0));
        if k != 0 {
            if k == prev {
                if let Some(last) = out.last_mut() {
                    last.end = t;
                    last.confidence = last.confidence.max(v);
                }
            } else {
                out.push(DecodedChar {
                    class: k,
                    confidence: v,
                    start: t,
                    end: t,
                });
            }
        }
        prev = k;
    }
    out
}

#[derive(Clone, Debug)]
struct Beam {
    prefix: Vec<DecodedChar>,
    p_blank: f32,
    p_char: f32,
}

impl Beam {
    fn total(&self) -> f32 {
        self.p_blank + self.p_char
    }
}

/// Prefix beam search with `width` beams (Hannun et al. 2014), in probability space with
/// per-frame rescaling. Returns the most probable labelling; character confidences are the
/// probability of the character at the frame where the prefix took it (the best frame when it
/// spans several).
pub fn beam_search(p: Probs<'_>, width: usize) -> Vec<DecodedChar> {
    let width = width.max(1);
    let mut beams = vec![Beam {
        prefix: Vec::new(),
        p_blank: 1.0,
        p_char: 0.0,
    }];
    for t in 0..p.frames() {
        let row = p.row(t);
        // Only classes with some mass are worth extending.
        let mut cands: Vec<usize> = (1..p.classes).filter(|&k| row[k] > 1e-3).collect();
        cands.sort_by(|&a, &b| row[b].total_cmp(&row[a]));
        cands.truncate(width.max(4));
        let mut next: Vec<Beam> = Vec::with_capacity(beams.len() * (cands.len() + 1));
        let add = |next: &mut Vec<Beam>, prefix: Vec<DecodedChar>, pb: f32, pc: f32| {
            if let Some(b) = next.iter_mut().find(|b| same(&b.prefix, &prefix)) {
                b.p_blank += pb;
                b.p_char += pc;
                // Keep the more confident alignment of the last character.
                if let (Some(l), Some(n)) = (b.prefix.last_mut(), prefix.last())
                    && n.confidence > l.confidence
                {
                    *l = *n;
                }
            } else {
                next.push(Beam {
                    prefix,
                    p_blank: pb,
                    p_char: pc,
                });
            }
        };
        for b in &beams {
            // Stay with a blank.
            add(&mut next, b.prefix.clone(), b.total() * row[0], 0.0);
            let last = b.prefix.last().map(|c| c.class);
            // Repeat the last character without a blank between: same prefix.
            if let Some(l) = last {
                let mut pre = b.prefix.clone();
                if let Some(c) = pre.last_mut() {
                    c.end = t;
                    c.confidence = c.confidence.max(row[l]);
                }
                add(&mut next, pre, 0.0, b.p_char * row[l]);
            }
            for &k in &cands {
                let mut pre = b.prefix.clone();
                pre.push(DecodedChar {
                    class: k,
                    confidence: row[k],
                    start: t,
                    end: t,
                });
                let pc = if Some(k) == last {
                    b.p_blank * row[k]
                } else {
                    b.total() * row[k]
                };
                add(&mut next, pre, 0.0, pc);
            }
        }
        next.sort_by(|a, b| b.total().total_cmp(&a.total()));
        next.truncate(width);
        let norm: f32 = next.iter().map(Beam::total).sum();
        if norm > 0.0 {
            for b in &mut next {
                b.p_blank /= norm;
                b.p_char /= norm;
            }
        }
        beams = next;
    }
    beams
        .into_iter()
        .next()
        .map(|b| b.prefix)
        .unwrap_or_default()
}

fn same(a: &[DecodedChar], b: &[DecodedChar]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.class == y.class)
}

/// Line confidence from character confidences: their geometric mean (1 for an empty line is
/// wrong, so an empty line has confidence 0).
pub fn line_confidence(chars: &[DecodedChar]) -> f32 {
    if chars.is_empty() {
        return 0.0;
    }
    let s: f32 = chars.iter().map(|c| c.confidence.max(1e-6).ln()).sum();
    (s / chars.len() as f32).exp()
}

/// The natural logarithms of per-frame probabilities, taken once for many labels.
#[derive(Debug, Clone)]
pub struct LogProbs {
    data: Vec<f32>,
    classes: usize,
}

impl LogProbs {
    /// `ln p` of every entry (floored at 1e-30, so a zero is very unlikely, not impossible).
    pub fn new(p: Probs<'_>) -> Self {
        Self {
            data: p.data.iter().map(|&x| x.max(1e-30).ln()).collect(),
            classes: p.classes,
        }
    }

    fn frames(&self) -> usize {
        self.data.len().checked_div(self.classes).unwrap_or(0)
    }

    fn at(&self, t: usize, c: usize) -> f32 {
        self.data
            .get(t * self.classes + c)
            .copied()
            .unwrap_or(-69.0)
    }
}

/// The log-probability that the frames spell `label` (class indices ≥ 1), summed over every
/// CTC alignment (the forward algorithm, in log space). −∞ when no alignment fits, e.g. a label
/// longer than the frames allow.
pub fn log_likelihood(lp: &LogProbs, label: &[usize]) -> f64 {
    let frames = lp.frames();
    if frames == 0 {
        return if label.is_empty() {
            0.0
        } else {
            f64::NEG_INFINITY
        };
    }
    // The label with blanks around and between its characters.
    let ext: Vec<usize> = (0..2 * label.len() + 1)
        .map(|s| if s % 2 == 0 { 0 } else { label[s / 2] })
        .collect();
    let add = |a: f32, b: f32| {
        if a == f32::NEG_INFINITY {
            b
        } else if b == f32::NEG_INFINITY {
            a
        } else {
            a.max(b) + (-(a - b).abs()).exp().ln_1p()
        }
    };
    let n = ext.len();
    let mut alpha = vec![f32::NEG_INFINITY; n];
    let mut next = vec![f32::NEG_INFINITY; n];
    alpha[0] = lp.at(0, 0);
    if n > 1 {
        alpha[1] = lp.at(0, ext[1]);
    }
    for t in 1..frames {
        // States more than 2 (t + 1) in cannot be reached yet, nor can those that leave too
        // few frames for the rest of the label.
        let lo = n.saturating_sub(2 * (frames - t));
        let hi = (2 * (t + 1)).min(n);
        next.iter_mut().for_each(|x| *x = f32::NEG_INFINITY);
        for s in lo..hi {
            let mut a = alpha[s];
            if s >= 1 {
                a = add(a, alpha[s - 1]);
            }
            if s >= 2 && ext[s] != 0 && ext[s] != ext[s - 2] {
                a = add(a, alpha[s - 2]);
            }
            next[s] = a + lp.at(t, ext[s]);
        }
        std::mem::swap(&mut alpha, &mut next);
    }
    f64::from(if n > 1 {
        add(alpha[n - 1], alpha[n - 2])
    } else {
        alpha[0]
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_likelihood_sums_every_alignment() {
        // Two frames, classes {blank, a}: "a" is spelled by "a-", "-a" and "aa".
        let (pb, pa) = (0.3f32, 0.7f32);
        let d = [pb, pa, pb, pa];
        let p = Probs {
            data: &d,
            classes: 2,
        };
        let want = f64::from(pa * pb + pb * pa + pa * pa).ln();
        assert!((log_likelihood(&LogProbs::new(p), &[1]) - want).abs() < 1e-6);
        // The empty label: only "--".
        assert!((log_likelihood(&LogProbs::new(p), &[]) - f64::from(pb * pb).ln()).abs() < 1e-6);
        // "aa" needs a blank between: three frames at least.
        assert_eq!(
            log_likelihood(&LogProbs::new(p), &[1, 1]),
            f64::NEG_INFINITY
        );
    }

    #[test]
    fn the_best_paths_label_is_the_likeliest_on_peaked_frames() {
        // "-m-7-7-" with 0.98 on the path: "m77" beats "m7", "m777" and "7m7".
        let seq = [0, 1, 0, 2, 0, 2, 0];
        let mut d = vec![0.01f32; seq.len() * 3];
        for (t, &k) in seq.iter().enumerate() {
            d[t * 3 + k] = 0.98;
        }
        let p = Probs {
            data: &d,
            classes: 3,
        };
        let best = log_likelihood(&LogProbs::new(p), &[1, 2, 2]);
        for other in [&[1, 2][..], &[1, 2, 2, 2], &[2, 1, 2]] {
            assert!(
                log_likelihood(&LogProbs::new(p), other) < best - 2.0,
                "{other:?}"
            );
        }
    }

    fn onehot(seq: &[usize], classes: usize) -> Vec<f32> {
        let mut v = vec![0.0; seq.len() * classes];
        for (t, &k) in seq.iter().enumerate() {
            v[t * classes + k] = 1.0;
        }
        v
    }

    #[test]
    fn greedy_collapses_repeats_and_blanks() {
        // "-m-7-7-" → "m77" (seed 002, Figure 3).
        let seq = [0, 1, 0, 2, 0, 2, 0];
        let d = onehot(&seq, 3);
        let out = greedy(Probs {
            data: &d,
            classes: 3,
        });
        assert_eq!(
            out.iter().map(|c| c.class).collect::<Vec<_>>(),
            vec![1, 2, 2]
        );
        let seq = [1, 1, 2, 2, 2, 0];
        let d = onehot(&seq, 3);
        let out = greedy(Probs {
            data: &d,
            classes: 3,
        });
        assert_eq!(out.len(), 2);
        assert_eq!((out[1].start, out[1].end), (2, 4));
    }

    #[test]
    fn beam_beats_greedy_when_paths_add_up() {
        // Two frames, classes {blank, a}. Best path is "--" (0.6·0.6 = 0.36), but "a" collects
        // 0.4·0.6 + 0.6·0.4 + 0.4·0.4 = 0.64.
        let d = vec![0.6, 0.4, 0.6, 0.4];
        let p = Probs {
            data: &d,
            classes: 2,
        };
        assert!(greedy(p).is_empty());
        let b = beam_search(p, 4);
        assert_eq!(b.iter().map(|c| c.class).collect::<Vec<_>>(), vec![1]);
    }

    proptest! {
        #[test]
        fn beam_equals_greedy_on_confident_frames(seq in proptest::collection::vec(0usize..5, 0..30)) {
            let d = onehot(&seq, 5);
            let p = Probs { data: &d, classes: 5 };
            let g: Vec<usize> = greedy(p).iter().map(|c| c.class).collect();
            let b: Vec<usize> = beam_search(p, 5).iter().map(|c| c.class).collect();
            prop_assert_eq!(g, b);
        }
    }

    #[test]
    fn confidence_is_geometric_mean() {
        let c = |p| DecodedChar {
            class: 1,
            confidence: p,
            start: 0,
            end: 0,
        };
        assert!((line_confidence(&[c(0.25), c(1.0)]) - 0.5).abs() < 1e-5);
        assert_eq!(line_confidence(&[]), 0.0);
    }
}
