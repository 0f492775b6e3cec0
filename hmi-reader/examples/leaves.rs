//! Prints every leaf of the segmentation of an image with its features and the text verdict.
//!
//!     cargo run --release -p hmi-reader --example leaves IMAGE [MASK.png]
//!
//! With MASK.png, also writes the ink map the cut works on (white: ink).

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: leaves IMAGE");
        std::process::exit(2);
    };
    let img = match image::open(&path) {
        Ok(i) => i.to_rgb8(),
        Err(e) => {
            eprintln!("{path}: {e}");
            std::process::exit(1);
        }
    };
    let gray = hmi_reader::gray::to_gray(&img);
    if let Some(out) = std::env::args().nth(2) {
        let mask = hmi_reader::segment::ink_mask(&gray, &Default::default());
        if let Err(e) = mask.save(&out) {
            eprintln!("{out}: {e}");
            std::process::exit(1);
        }
    }
    for l in hmi_reader::segment::segment_leaves(&gray, &Default::default()) {
        let b = l.bbox.rounded();
        let f = l.features;
        println!(
            "{} {:?} h={} w={} density={:.2} runs={:.2}",
            if l.is_text { "TEXT" } else { "    " },
            b,
            f.height,
            f.width,
            f.density,
            f.runs_per_column
        );
    }
}
