//! `cargo xtask mask-score --data DIR`: the automatic cloud mask scored against hand-made ground
//! truth.
//!
//! `DIR` holds one folder a set, each with `images/NAME.png` (or `.jpg`), `gt/NAME.png` (grey:
//! white = cloud, black = sky, mid grey 64..191 = not scored, such as the border of a whole-sky
//! frame or the sun) and optionally `holdout.txt`, one image name a line: the held-out part,
//! never looked at while choosing the mask's thresholds. Every image is masked at the working
//! size (its long side at most `--max-size`, default 800, as `cloudfit estimate` does) and
//! compared there; precision, recall and F are those of the cloud class (a pixel the mask calls
//! other counts as not cloud), pixel error the fraction of scored pixels whose cloud/not-cloud
//! call is wrong. Pooled figures sum the pixel counts over the images.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use cloudfit_atmosphere::photo::{MaskConfig, PhotoError, PixelClass, cloud_mask};

/// Which part of each set to score.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Part {
    Tune,
    Holdout,
    All,
}

/// Pixel counts of the cloud class against the ground truth.
#[derive(Clone, Copy, Debug, Default)]
struct Counts {
    true_cloud: u64,
    false_cloud: u64,
    missed_cloud: u64,
    true_clear: u64,
}

impl Counts {
    fn add(&mut self, other: &Counts) {
        self.true_cloud += other.true_cloud;
        self.false_cloud += other.false_cloud;
        self.missed_cloud += other.missed_cloud;
        self.true_clear += other.true_clear;
    }

    fn scored(&self) -> u64 {
        self.true_cloud + self.false_cloud + self.missed_cloud + self.true_clear
    }

    /// Precision, recall and F of the cloud class; a class absent from both truth and mask
    /// counts as perfectly found.
    fn precision_recall_f(&self) -> (f64, f64, f64) {
        let (tp, fp, fn_) = (
            self.true_cloud as f64,
            self.false_cloud as f64,
            self.missed_cloud as f64,
        );
        let precision = if tp + fp > 0.0 { tp / (tp + fp) } else { 1.0 };
        let recall = if tp + fn_ > 0.0 { tp / (tp + fn_) } else { 1.0 };
        let f = if tp + fp + fn_ > 0.0 {
            2.0 * tp / (2.0 * tp + fp + fn_)
        } else {
            1.0
        };
        (precision, recall, f)
    }

    fn pixel_error(&self) -> f64 {
        (self.false_cloud + self.missed_cloud) as f64 / self.scored().max(1) as f64
    }
}

/// One image's result.
struct ImageScore {
    name: String,
    held_out: bool,
    counts: Counts,
    /// Fraction of the whole frame the mask calls cloud, and of the scored pixels the truth does.
    mask_cloud: f64,
    truth_cloud: f64,
    megapixels: f64,
    seconds: f64,
}

/// The options of the task.
struct Options {
    data: PathBuf,
    part: Part,
    max_size: usize,
    only: Option<String>,
    dump: Option<PathBuf>,
}

/// Runs the task from its command-line arguments (after `mask-score`).
pub fn run(args: &[String]) -> anyhow::Result<()> {
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let part = match value("--part").as_deref() {
        None | Some("all") => Part::All,
        Some("tune") => Part::Tune,
        Some("holdout") => Part::Holdout,
        Some(other) => bail!("--part takes tune, holdout or all, not {other:?}"),
    };
    let options = Options {
        data: PathBuf::from(value("--data").context("mask-score needs --data DIR")?),
        part,
        max_size: value("--max-size")
            .map(|v| v.parse::<usize>())
            .transpose()
            .context("--max-size takes a whole number")?
            .unwrap_or(800)
            .max(16),
        only: value("--only"),
        dump: value("--dump").map(PathBuf::from),
    };
    score(&options)
}

/// The sets under the data folder: sub-folders holding `images` and `gt`, sorted by name.
fn sets(data: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut sets: Vec<PathBuf> = std::fs::read_dir(data)
        .with_context(|| format!("{}: cannot list the folder", data.display()))?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| p.join("images").is_dir() && p.join("gt").is_dir())
        .collect();
    sets.sort();
    if sets.is_empty() {
        bail!(
            "{}: no set (a folder with images/ and gt/) found",
            data.display()
        );
    }
    Ok(sets)
}

fn score(options: &Options) -> anyhow::Result<()> {
    let mut pooled = [Counts::default(); 2];
    let (mut pooled_seconds, mut pooled_megapixels) = (0.0, 0.0);
    let mut whole_frame = Vec::new();
    println!(
        "{:<10} {:<22} {:>5} {:>6} {:>6} {:>6} {:>7} {:>6} {:>6} {:>7}",
        "set", "image", "part", "prec", "recall", "F", "error", "mask", "truth", "ms/MP"
    );
    for set in sets(&options.data)? {
        let set_name = set
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if options.only.as_ref().is_some_and(|o| !set_name.contains(o)) {
            continue;
        }
        let scores = score_set(&set, options)?;
        let mut totals = [Counts::default(); 2];
        for s in &scores {
            let (p, r, f) = s.counts.precision_recall_f();
            println!(
                "{set_name:<10} {:<22} {:>5} {p:>6.3} {r:>6.3} {f:>6.3} {:>6.1}% {:>6.3} {:>6.3} {:>7.0}",
                s.name,
                if s.held_out { "held" } else { "tune" },
                100.0 * s.counts.pixel_error(),
                s.mask_cloud,
                s.truth_cloud,
                1e3 * s.seconds / s.megapixels
            );
            totals[usize::from(s.held_out)].add(&s.counts);
            pooled_seconds += s.seconds;
            pooled_megapixels += s.megapixels;
            if s.mask_cloud >= 0.99 && s.truth_cloud < 0.9 {
                whole_frame.push(format!("{set_name}/{}", s.name));
            }
        }
        for (held, label) in [(false, "tune"), (true, "held")] {
            let n = scores.iter().filter(|s| s.held_out == held).count();
            if n > 0 {
                summary(
                    &format!("{set_name} {label} ({n})"),
                    &totals[usize::from(held)],
                );
            }
            pooled[usize::from(held)].add(&totals[usize::from(held)]);
        }
    }
    println!();
    for (held, label) in [(false, "tune"), (true, "held out")] {
        if pooled[usize::from(held)].scored() > 0 {
            summary(&format!("pooled {label}"), &pooled[usize::from(held)]);
        }
    }
    if pooled.iter().all(|c| c.scored() > 0) {
        let mut all = pooled[0];
        all.add(&pooled[1]);
        summary("pooled", &all);
    }
    println!(
        "{:.0} ms a megapixel on average ({:.2} s for {:.2} megapixels)",
        1e3 * pooled_seconds / pooled_megapixels.max(1e-9),
        pooled_seconds,
        pooled_megapixels
    );
    println!(
        "frames wrongly marked cloud all over (>= 99 % cloud, truth < 90 %): {}{}",
        whole_frame.len(),
        if whole_frame.is_empty() {
            String::new()
        } else {
            format!(" ({})", whole_frame.join(", "))
        }
    );
    Ok(())
}

fn summary(label: &str, counts: &Counts) {
    let (p, r, f) = counts.precision_recall_f();
    println!(
        "{label:<24} precision {p:.3}  recall {r:.3}  F {f:.3}  pixel error {:.1} %",
        100.0 * counts.pixel_error()
    );
}

/// Scores every image of one set (of the part asked for), in name order.
fn score_set(set: &Path, options: &Options) -> anyhow::Result<Vec<ImageScore>> {
    let holdout: HashSet<String> = match std::fs::read_to_string(set.join("holdout.txt")) {
        Ok(text) => text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .map(str::to_owned)
            .collect(),
        Err(_) => HashSet::new(),
    };
    let images_dir = set.join("images");
    let mut images: Vec<PathBuf> = std::fs::read_dir(&images_dir)
        .with_context(|| format!("{}: cannot list the folder", images_dir.display()))?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .is_some_and(|e| ["png", "jpg", "jpeg"].contains(&e.to_string_lossy().as_ref()))
        })
        .collect();
    images.sort();
    let mut scores = Vec::new();
    for image in images {
        let name = image
            .file_stem()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let held_out = holdout.contains(&name);
        let wanted = match options.part {
            Part::All => true,
            Part::Tune => !held_out,
            Part::Holdout => held_out,
        };
        if wanted {
            let truth = set.join("gt").join(format!("{name}.png"));
            scores.push(score_image(&image, &truth, &name, held_out, options)?);
        }
    }
    Ok(scores)
}

/// What the ground truth says of a pixel.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Truth {
    Cloud,
    Clear,
    Unscored,
}

fn score_image(
    image: &Path,
    truth_path: &Path,
    name: &str,
    held_out: bool,
    options: &Options,
) -> anyhow::Result<ImageScore> {
    let photo = cloudfit_scene::load_photo(image)?;
    let truth_photo = cloudfit_scene::load_photo(truth_path)?;
    if (truth_photo.width, truth_photo.height) != (photo.width, photo.height) {
        bail!(
            "{}: {}x{} pixels, but its image is {}x{}",
            truth_path.display(),
            truth_photo.width,
            truth_photo.height,
            photo.width,
            photo.height
        );
    }
    let work = photo.resized(options.max_size);
    let (w, h) = (work.width, work.height);
    // The truth at the working size: the nearest full-size pixel.
    let truth: Vec<Truth> = (0..w * h)
        .map(|p| {
            let x = ((p % w) * photo.width + photo.width / 2) / w;
            let y = ((p / w) * photo.height + photo.height / 2) / h;
            match truth_photo.codes[y.min(photo.height - 1) * photo.width + x.min(photo.width - 1)]
                [0]
            {
                0..=63 => Truth::Clear,
                192..=255 => Truth::Cloud,
                _ => Truth::Unscored,
            }
        })
        .collect();
    let start = Instant::now();
    let classes = match cloud_mask(&work.codes, w, h, &MaskConfig::default()) {
        Ok(mask) => mask.classes,
        // No cloud found: every pixel is clear.
        Err(PhotoError::NoCloud { .. }) => vec![PixelClass::Sky; w * h],
        Err(error) => return Err(error).with_context(|| image.display().to_string()),
    };
    let seconds = start.elapsed().as_secs_f64();
    let mut counts = Counts::default();
    let mut truth_cloud = 0_u64;
    for (&t, &c) in truth.iter().zip(&classes) {
        let cloud = c == PixelClass::Cloud;
        match (t, cloud) {
            (Truth::Cloud, true) => counts.true_cloud += 1,
            (Truth::Cloud, false) => counts.missed_cloud += 1,
            (Truth::Clear, true) => counts.false_cloud += 1,
            (Truth::Clear, false) => counts.true_clear += 1,
            (Truth::Unscored, _) => {}
        }
        truth_cloud += u64::from(t == Truth::Cloud);
    }
    if let Some(dir) = &options.dump {
        dump(dir, name, &work.codes, &classes, &truth, w, h)?;
    }
    let mask_cloud =
        classes.iter().filter(|&&c| c == PixelClass::Cloud).count() as f64 / (w * h) as f64;
    Ok(ImageScore {
        name: name.to_owned(),
        held_out,
        counts,
        mask_cloud,
        truth_cloud: truth_cloud as f64 / counts.scored().max(1) as f64,
        megapixels: (w * h) as f64 / 1e6,
        seconds,
    })
}

/// Writes `dir/name.png`: the photo, its mask's classes, and the agreement with the truth side by
/// side. Classes: sky blue, cloud white, other brown. Agreement: right cloud white, right clear
/// black, false cloud red, missed cloud yellow, not scored grey.
fn dump(
    dir: &Path,
    name: &str,
    codes: &[[u8; 3]],
    classes: &[PixelClass],
    truth: &[Truth],
    w: usize,
    h: usize,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    let mut out = vec![[0_u8; 3]; 3 * w * h];
    for y in 0..h {
        for x in 0..w {
            let p = y * w + x;
            let row = y * 3 * w;
            out[row + x] = codes[p];
            out[row + w + x] = match classes[p] {
                PixelClass::Sky => [40, 110, 230],
                PixelClass::Cloud => [255, 255, 255],
                PixelClass::Other => [140, 90, 40],
            };
            let cloud = classes[p] == PixelClass::Cloud;
            out[row + 2 * w + x] = match (truth[p], cloud) {
                (Truth::Cloud, true) => [255, 255, 255],
                (Truth::Clear, false) => [0, 0, 0],
                (Truth::Clear, true) => [230, 30, 30],
                (Truth::Cloud, false) => [240, 220, 0],
                (Truth::Unscored, _) => [110, 110, 110],
            };
        }
    }
    let path = dir.join(format!("{name}.png"));
    cloudfit_scene::write_png_codes(&path, 3 * w, h, &out)?;
    Ok(())
}
