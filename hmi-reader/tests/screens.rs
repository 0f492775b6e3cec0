//! Segmentation of whole rendered screens (every controller style) against their truth.

use hmi_reader::BBox;
use hmi_reader::segment::{SegmentOptions, segment_leaves, segment_lines};
use hmi_synth::screen::{ScreenContent, ScreenStyle, render_screen};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn to_bbox(r: hmi_synth::draw::Rect) -> BBox {
    BBox::new(r.x, r.y, r.w, r.h)
}

#[test]
fn screens_split_into_their_text_lines() {
    let opts = SegmentOptions::default();
    let (mut truth_n, mut found, mut pred_n, mut on_text) = (0, 0, 0, 0);
    for style in ScreenStyle::ALL {
        for seed in 1..=3 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let content = ScreenContent::random(&mut rng, &[]);
            let s = render_screen(style, 1280, 800, &content, &mut rng).unwrap();
            let gray = hmi_reader::gray::to_gray(&s.image);
            let pred = segment_lines(&gray, &opts);
            let truth: Vec<BBox> = s.lines.iter().map(|l| to_bbox(l.bbox)).collect();
            truth_n += truth.len();
            // A truth line is found when predicted boxes lying inside it cover most of it.
            for t in &truth {
                let covered: f32 = pred
                    .iter()
                    .filter(|p| p.covered_by(&grow(t, 3.0)) > 0.8)
                    .map(|p| p.area())
                    .sum();
                if covered >= 0.6 * t.area() {
                    found += 1;
                }
            }
            pred_n += pred.len();
            on_text += pred
                .iter()
                .filter(|p| truth.iter().any(|t| p.covered_by(&grow(t, 3.0)) > 0.8))
                .count();
        }
    }
    let recall = found as f32 / truth_n as f32;
    let precision = on_text as f32 / pred_n as f32;
    eprintln!(
        "segmentation on rendered screens: recall {recall:.3} ({found}/{truth_n}), precision {precision:.3} ({on_text}/{pred_n})"
    );
    // Measured when the thresholds were set: recall 0.78, precision 0.88 (hmi-reader/README.md).
    assert!(recall >= 0.75, "recall {recall}");
    assert!(precision >= 0.85, "precision {precision}");
}

#[test]
fn widgets_are_not_read_as_text() {
    let opts = SegmentOptions::default();
    for style in [ScreenStyle::AxisLike, ScreenStyle::HaasLike] {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let content = ScreenContent::random(&mut rng, &[]);
        let s = render_screen(style, 1280, 800, &content, &mut rng).unwrap();
        let gray = hmi_reader::gray::to_gray(&s.image);
        let leaves = segment_leaves(&gray, &opts);
        let inside_widgets: Vec<_> = leaves
            .iter()
            .filter(|l| {
                l.is_text
                    && s.widgets
                        .iter()
                        .any(|w| l.bbox.covered_by(&to_bbox(*w)) > 0.9)
            })
            .collect();
        assert!(inside_widgets.len() <= 1, "{style:?}: {inside_widgets:?}");
    }
}

fn grow(b: &BBox, m: f32) -> BBox {
    BBox::new(b.x - m, b.y - m, b.w + 2.0 * m, b.h + 2.0 * m)
}

/// The lines the segmenter finds in a camera crop under `tests/fixtures/` and the texts the
/// bundled reader reads in it (no rectification: the crop is the tracked screen region).
fn camera_fixture(name: &str) -> (Vec<BBox>, Vec<String>) {
    let path = format!("{}/tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"));
    let img = image::open(&path).unwrap();
    let lines = segment_lines(&img.to_luma8(), &SegmentOptions::default());
    let reader = hmi_reader::Reader::bundled().unwrap();
    let opts = hmi_reader::ReadOptions {
        rectify: hmi_reader::Rectify::Off,
        ..Default::default()
    };
    let read = reader.read_screen(&img.to_rgb8(), &opts).unwrap();
    (lines, read.lines.into_iter().map(|l| l.text).collect())
}

/// A Fanuc-like screen's title bar as the cell camera saw it (seed 32 of the rendered cell
/// recordings, frame 187, the tracked screen region in gray): moiré broke the bar's slanted edges
/// into dashes that glued "PROGRAM CHECK" and "O5999 N00435" into one piece the bar's height.
/// They must come out as two lines of the screen's text height, and the first must read.
#[test]
fn the_words_of_a_title_bar_under_moire_come_apart() {
    let (lines, texts) = camera_fixture("fanuc_title_bar_moire.png");
    let bar: Vec<&BBox> = lines.iter().filter(|l| l.y < 50.0).collect();
    assert_eq!(bar.len(), 2, "{lines:?}");
    for l in &bar {
        assert!(l.h <= 10.0 && l.w < 100.0, "{l:?}");
    }
    assert!(texts.iter().any(|t| t == "PROGRAM CHECK"), "{texts:?}");
}

/// A camera frame's Fanuc-like screen (rendered seed 53, frame 302, after the program's end):
/// the title bar's dashed lower edge runs right under its words, so the bar is one piece only
/// 1.4 line heights high, its words at its two ends and its ink sparse (density 0.16). Cut again
/// at a higher contrast, its words come apart, and the header with the sequence number reads.
#[test]
fn the_number_in_a_title_bar_hardly_taller_than_a_line_is_read() {
    let (lines, texts) = camera_fixture("fanuc_camera_title_bar_low.png");
    let bar: Vec<&BBox> = lines.iter().filter(|l| l.y < 20.0).collect();
    assert_eq!(bar.len(), 2, "{lines:?}");
    for l in &bar {
        assert!(l.h <= 8.0 && l.w < 100.0, "{l:?}");
    }
    assert!(texts.iter().any(|t| t.starts_with("O9465 N")), "{texts:?}");
}

/// A camera frame's Fanuc-like screen (rendered seed 61, frame 190): the moiré breaks the title
/// bar's edges into dashes that fill its rows but leave it too sparse to be text (density 0.08),
/// so the bar was dropped with the sequence number in it. Cut again at a higher contrast, its
/// words come apart from the dashes.
#[test]
fn the_number_in_a_sparse_dashed_title_bar_is_read() {
    let (lines, texts) = camera_fixture("fanuc_camera_title_bar_dashed.png");
    let bar: Vec<&BBox> = lines.iter().filter(|l| l.y < 60.0).collect();
    assert!(
        bar.iter()
            .any(|l| l.x > 400.0 && l.w < 100.0 && l.h <= 10.0),
        "{lines:?}"
    );
    assert!(texts.iter().any(|t| t.starts_with("O6285 N")), "{texts:?}");
}

/// An AXIS-like screen as `cell-sim` draws it, read whole: the bar behind the listing's current
/// line tells the block being run, so `Paused` at an M01 is an optional stop and at a G01 a
/// feed hold; the same screen read with a family that reads no bars knows no block.
#[test]
fn an_axis_screen_tells_its_stop_by_the_bar_in_its_listing() {
    use hmi_reader::vocab::Vocabulary;
    use hmi_reader::{ReadOptions, Reader};
    use machine_state::Execution;
    let reader = Reader::bundled().unwrap();
    let program: Vec<String> = [
        "N0420 G01 Z-3.813 F825",
        "N0430 G01 X150.800 Y56.821",
        "N0435 M01",
        "N0440 G03 X150.000 Y80.024 R38.283",
        "N0450 G01 X137.230 Y81.124",
        "N0460 G01 X128.903 Y76.609",
        "N0470 G01 X158.000 Y84.669",
    ]
    .map(String::from)
    .to_vec();
    let read = |current: usize, family: &str| {
        let mut rng = ChaCha8Rng::seed_from_u64(19);
        let content = ScreenContent {
            status: "Paused".into(),
            alarm: None,
            program: program.clone(),
            current,
            positions: vec![('X', 150.8), ('Y', 56.821), ('Z', -3.813)],
            feed: 0.0,
            spindle: 0.0,
            program_number: None,
            sequence_number: None,
            part_count: None,
        };
        let s = render_screen(ScreenStyle::AxisLike, 1280, 800, &content, &mut rng).unwrap();
        let opts = ReadOptions {
            vocabularies: vec![Vocabulary::bundled(family).unwrap()],
            ..ReadOptions::default()
        };
        reader.read_screen(&s.image, &opts).unwrap().fields
    };
    let f = read(2, "linuxcnc");
    assert_eq!(f.execution, Execution::OptionalStop, "{f:?}");
    assert_eq!(f.fields.block.as_deref(), Some("N0435 M01"));
    let f = read(3, "linuxcnc");
    assert_eq!(f.execution, Execution::FeedHold, "{f:?}");
    assert_eq!(f.fields.line_number, Some(440));
    assert!(!f.ambiguous);
    let f = read(2, "fanuc");
    assert_eq!(f.fields.block, None, "{f:?}");
}

/// An AXIS-like screen's tracked box as the cell camera saw it (rendered seed 41, frame 287,
/// the box with its margin): no outline of the screen is found in it, and its status word
/// `Running`, 5 px high and faint, is blurred into one blob without a gap between its letters,
/// so it is not taken for text. With the screen's corners carried over from a frame that found
/// them (here the renderer's), the blob lies on the layout's mode line: it is read there, and
/// kept because it reads as one of the mode line's words.
#[test]
fn a_status_word_blurred_into_one_blob_is_read_where_the_layout_puts_it() {
    use hmi_reader::vocab::Vocabulary;
    use hmi_reader::{ReadOptions, Reader, Rectify, mode_line_phrases};
    use machine_state::Execution;
    let path = format!(
        "{}/tests/fixtures/axis_camera_status_blob.png",
        env!("CARGO_MANIFEST_DIR")
    );
    let img = image::open(&path).unwrap().to_rgb8();
    let reader = Reader::bundled().unwrap();
    let vocabularies = vec![Vocabulary::bundled("linuxcnc").unwrap()];
    let opts = ReadOptions {
        rectify: Rectify::Crop,
        vocabularies: vocabularies.clone(),
        ..ReadOptions::default()
    };
    let alone = reader.read_screen(&img, &opts).unwrap();
    assert_eq!(alone.screen, None);
    let status = |l: &&hmi_reader::TextLine| l.bbox.y > 270.0 && l.bbox.x < 100.0;
    assert!(!alone.lines.iter().any(|l| status(&l)), "{:?}", alone.lines);
    assert_eq!(alone.fields.execution, Execution::Unknown);
    let corners = [(34.3, 8.6), (496.5, 7.6), (493.1, 295.2), (37.9, 294.0)];
    let read = reader.read_screen_or(&img, &opts, Some(corners)).unwrap();
    assert!(read.screen_carried);
    assert_eq!(read.screen, Some(corners));
    assert_eq!(
        read.fields.execution,
        Execution::Active,
        "{:?}",
        read.fields
    );
    let word: Vec<_> = read.lines.iter().filter(status).collect();
    assert_eq!(word.len(), 1, "{word:?}");
    assert_eq!(word[0].text, "Running");
    // Every line the carried corners added is a word of the mode line: the blobs there that
    // read as none of them are dropped, and no blob elsewhere is read.
    let on_bar = mode_line_phrases(&vocabularies, 0.1, 0.96);
    for l in &read.lines {
        if !alone.lines.iter().any(|a| a.bbox == l.bbox) {
            assert!(on_bar.contains(&l.text), "{l:?}");
        }
    }
}
