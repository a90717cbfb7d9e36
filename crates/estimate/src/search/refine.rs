//! The refinement phase of the histogram search: Nelder-Mead below the genes' grid from the
//! genetic phase's best distinct individuals, on the earth mover's distance
//! ([`crate::transport::TransportObjective`]), each channel's air extinction searched inside
//! every evaluation.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use cloudfit_integrator::CloudTerms;

use crate::pixel_rays::PixelEvaluator;

use super::terms::{PanelCache, TermCache};
use super::{
    Genes, HistoryEntry, Phase, Problem, Progress, emd_similarity, sky_of, stratified_pixels,
};

/// A start or the outcome of a refinement.
#[derive(Clone, Copy, Debug)]
pub(super) struct Refined {
    pub genes: Genes,
    pub air_extinction: [f64; 3],
    /// Objective evaluations spent on it.
    pub evaluations: usize,
    /// The transport distance at `genes` (infinite for a start not refined yet).
    pub distance: f64,
}

/// What the refinement phase found: the closest refinement and the evaluations of all.
pub(super) struct RefinementOutcome {
    pub winner: Option<Refined>,
    pub evaluations: usize,
}

/// The starts of the refinement: the genetic phase's best individual, then the next best ones
/// that lie at least eight grid steps away from every start already taken (other basins of a
/// rugged landscape), at most `refine_starts` in all.
pub(super) fn choose_starts(
    problem: &Problem<'_>,
    best: Genes,
    evaluated: &mut [(Genes, f64)],
) -> Vec<Genes> {
    let config = problem.config;
    evaluated.sort_by(|x, y| y.1.total_cmp(&x.1));
    let ranges = problem.ranges();
    let grid_step = problem.grid_step();
    let mut starts = vec![best];
    for (candidate, _) in evaluated.iter() {
        if starts.len() >= config.tuning.refine_starts.max(1) {
            break;
        }
        let c = candidate.to_array();
        let far = starts.iter().all(|s| {
            let s = s.to_array();
            (0..3).any(|a| (c[a] - s[a]).abs() / ranges[a].width().max(1e-300) >= 8.0 * grid_step)
        });
        if far {
            starts.push(*candidate);
        }
    }
    starts
}

/// One refinement step: evaluations into the start, and the closest point so far (its
/// distance, genes and air extinctions).
#[derive(Clone, Copy, Debug)]
pub(super) struct Step {
    pub evaluations: usize,
    pub distance: f64,
    pub genes: Genes,
    pub air: [f64; 3],
}

/// One refinement step of a start, for the history: seconds since the search began, and the
/// step.
type StepRecord = (f64, Step);

/// Refines every start (the first on this thread, which shows the progress of all, the others
/// side by side on scoped threads) and keeps the closest; the history gets every step, in the
/// order of the starts, as one after the other would give it. `generations` is the genetic
/// phase's count, which the history's step numbers continue.
pub(super) fn run(
    problem: &Problem<'_>,
    starts: Vec<Refined>,
    full_cache: &mut TermCache<'_>,
    full_panels: &PanelCache,
    generations: usize,
    history: &mut Vec<HistoryEntry>,
    progress: &mut dyn FnMut(&Progress),
) -> RefinementOutcome {
    let config = problem.config;
    let total_steps = config.tuning.refine_evaluations * problem.rounds() * starts.len();
    let steps_done = AtomicUsize::new(0);
    // The smallest distance so far, as the bits of a non-negative f64 (ordered alike).
    let best_bits = AtomicU64::new(f64::INFINITY.to_bits());
    let mut starts = starts.into_iter();
    let first = starts.next();
    let others: Vec<Refined> = starts.collect();
    let mut outcomes: Vec<(Refined, Vec<StepRecord>)> = Vec::new();
    std::thread::scope(|scope| {
        let handles: Vec<_> = others
            .into_iter()
            .map(|refined| {
                let (steps_done, best_bits) = (&steps_done, &best_bits);
                scope.spawn(move || {
                    // Each start compares its own visible pixels, when it chooses them.
                    let own_panels = problem
                        .facts
                        .visibility_threshold
                        .map(|_| PanelCache::new(config.tuning.evaluator.interpolate_extinction));
                    let panels = own_panels.as_ref().unwrap_or(full_panels);
                    let mut cache = TermCache::new(PixelEvaluator::new(
                        problem.samples,
                        config.tuning.evaluator,
                    ));
                    let mut steps = Vec::new();
                    let refined =
                        refine_start(problem, refined, &mut cache, panels, &mut |step: Step| {
                            steps.push((problem.start.elapsed().as_secs_f64(), step));
                            steps_done.fetch_add(1, Ordering::Relaxed);
                            best_bits.fetch_min(step.distance.to_bits(), Ordering::Relaxed);
                        });
                    (refined, steps)
                })
            })
            .collect();
        if let Some(refined) = first {
            let mut steps = Vec::new();
            let refined = refine_start(
                problem,
                refined,
                full_cache,
                full_panels,
                &mut |step: Step| {
                    steps.push((problem.start.elapsed().as_secs_f64(), step));
                    let done = steps_done.fetch_add(1, Ordering::Relaxed) + 1;
                    let bits = step.distance.to_bits();
                    let best = best_bits.fetch_min(bits, Ordering::Relaxed).min(bits);
                    progress(&Progress {
                        phase: Phase::Refinement,
                        step: done,
                        total: total_steps,
                        best: emd_similarity(f64::from_bits(best)),
                    });
                },
            );
            outcomes.push((refined, steps));
        }
        for handle in handles {
            match handle.join() {
                Ok(outcome) => outcomes.push(outcome),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    });
    in_start_order(problem, outcomes, full_panels, generations, history)
}

/// The starts' outcomes in the order of the starts: the same history and winner as one after
/// the other would give, eq. 5 at the closest point so far beside its distance.
fn in_start_order(
    problem: &Problem<'_>,
    outcomes: Vec<(Refined, Vec<StepRecord>)>,
    full_panels: &PanelCache,
    generations: usize,
    history: &mut Vec<HistoryEntry>,
) -> RefinementOutcome {
    let mut winner: Option<Refined> = None;
    let mut closest: Option<Step> = None;
    let mut spent = 0usize;
    let mut eq5 = Eq5Memo::new(problem, full_panels);
    for (refined, steps) in outcomes {
        for (seconds, step) in steps {
            if closest.is_none_or(|c| step.distance < c.distance) {
                closest = Some(step);
            }
            let closest = closest.unwrap_or(step);
            history.push(HistoryEntry {
                seconds,
                generation: generations + spent + step.evaluations,
                best: eq5.at(closest.genes, closest.air),
                mean: f64::NAN,
                own: emd_similarity(closest.distance),
                phase: Phase::Refinement,
            });
        }
        spent += refined.evaluations;
        if winner
            .as_ref()
            .is_none_or(|w| refined.distance < w.distance)
        {
            winner = Some(refined);
        }
    }
    RefinementOutcome {
        winner,
        evaluations: spent,
    }
}

/// One start refined, round after round (with an automatic mask the photo's cloud is what
/// departs visibly from its sky, so the render is compared over the pixels that do so too:
/// chosen at the current estimate, refined, chosen again); `report` gets each step's
/// evaluations so far and its distance.
fn refine_start(
    problem: &Problem<'_>,
    mut refined: Refined,
    full_cache: &mut TermCache<'_>,
    panels: &PanelCache,
    report: &mut dyn FnMut(Step),
) -> Refined {
    for _ in 0..problem.rounds() {
        let candidates = problem.facts.visibility_threshold.map(|threshold| {
            let terms = full_cache.get(refined.genes.extinction);
            visible_pixels(
                problem,
                &terms,
                refined.genes,
                refined.air_extinction,
                threshold,
            )
        });
        let before = refined.evaluations;
        refined = nelder_mead(
            problem,
            refined.genes,
            candidates.as_deref(),
            panels,
            &mut |step: Step| {
                report(Step {
                    evaluations: before + step.evaluations,
                    ..step
                })
            },
        );
        refined.evaluations += before;
    }
    refined
}

/// The refinement's distance over `subset` of the compared pixels (all when `None`), with the
/// photo's facts and the tuning's air search.
fn transport_objective(
    problem: &Problem<'_>,
    subset: Option<&[u32]>,
) -> crate::transport::TransportObjective {
    let config = problem.config;
    let mut objective = crate::transport::TransportObjective::new(
        &problem.photo.over(subset),
        sky_of(problem.sky_per_cloud_pixel, subset),
        problem.sun_color,
        problem.air_distance,
        config.air_search().max,
    );
    objective.fit_sky_level = problem.facts.fit_sky_level;
    objective.air_scan_pixels = config.tuning.refine_air_scan_pixels;
    objective.air_narrowing = config.tuning.refine_air_narrowing;
    objective
}

/// Nelder-Mead over (extinction, albedo, ambient), in coordinates scaled by each range, on the
/// transport distance over at most `refine_pixels` of `candidates` (of every compared pixel
/// when `None`), each channel's air extinction optimised inside every evaluation.
fn nelder_mead(
    problem: &Problem<'_>,
    start: Genes,
    candidates: Option<&[u32]>,
    panels: &PanelCache,
    on_step: &mut dyn FnMut(Step),
) -> Refined {
    let config = problem.config;
    let subset = stratified_pixels(
        candidates,
        problem.samples.len(),
        config.tuning.refine_pixels,
    );
    let objective = transport_objective(problem, subset.as_deref());
    let evaluator = match &subset {
        Some(s) => PixelEvaluator::with_subset(problem.samples, s, config.tuning.evaluator),
        None => PixelEvaluator::new(problem.samples, config.tuning.evaluator),
    };
    let ranges = problem.ranges();
    let to_params = |x: &[f64; 3]| -> [f64; 3] {
        [0, 1, 2].map(|a| ranges[a].clamp(ranges[a].min + x[a] * ranges[a].width()))
    };
    let evaluations = std::cell::Cell::new(0usize);
    panels.cover(&subset);
    let mut cache: HashMap<[u64; 3], (f64, [f64; 3])> = HashMap::new();
    // The closest point evaluated so far (the simplex's best vertex), for the history.
    let closest = std::cell::Cell::new((f64::INFINITY, start, [0.0; 3]));
    let mut f = |x: &[f64; 3]| -> (f64, [f64; 3]) {
        let p = to_params(x);
        let key = p.map(f64::to_bits);
        let result = match cache.get(&key) {
            Some(&hit) => hit,
            None => {
                evaluations.set(evaluations.get() + 1);
                let terms = panels.terms(&evaluator, p[0]);
                let result = objective.evaluate(&terms, p[1], p[2]);
                cache.insert(key, result);
                result
            }
        };
        if result.0 < closest.get().0 {
            closest.set((result.0, Genes::from_array(p), result.1));
        }
        result
    };
    let start = start.to_array();
    let scale = |a: usize, v: f64| (v - ranges[a].min) / ranges[a].width().max(1e-300);
    let x0 = [scale(0, start[0]), scale(1, start[1]), scale(2, start[2])];
    let grid_step = problem.grid_step();
    let clamp01 = |x: [f64; 3]| x.map(|v| v.clamp(0.0, 1.0));
    let mut iteration = 0usize;
    let mut best_point = (x0, f(&x0).0);

    // Nelder-Mead stalls on the plateaus of a piecewise-constant distance: restart it from its
    // best point with a fresh, larger simplex until a restart no longer improves.
    for restart in 0..4 {
        // Initial simplex: a few grid steps along each axis (fixed ranges stay put).
        let step = grid_step * [6.0, 12.0, 6.0, 24.0][restart];
        let movable = ranges.map(|r| r.width() > 0.0);
        let mut simplex = crate::simplex::axis_simplex(best_point, step, movable, &mut |x| f(x).0);
        crate::simplex::minimise(
            &mut simplex,
            &mut |x| f(x).0,
            &clamp01,
            config.tuning.refine_tolerance,
            &mut |_, _| {
                if evaluations.get() >= config.tuning.refine_evaluations {
                    return false;
                }
                iteration += 1;
                let (distance, genes, air) = closest.get();
                on_step(Step {
                    evaluations: iteration,
                    distance,
                    genes,
                    air,
                });
                true
            },
        );
        let improved = simplex[0].1 < best_point.1;
        if simplex[0].1 <= best_point.1 {
            best_point = simplex[0];
        }
        if (!improved && restart > 0) || evaluations.get() >= config.tuning.refine_evaluations {
            break;
        }
    }
    let best = best_point.0;
    let (distance, air_extinction) = f(&best);
    Refined {
        genes: Genes::from_array(to_params(&best)),
        air_extinction,
        evaluations: evaluations.get(),
        distance,
    }
}

/// The cloud pixels (indices into the samples' cloud pixels) whose render at `genes` and `air`
/// departs from the sky behind it by at least `threshold` code values in some channel.
fn visible_pixels(
    problem: &Problem<'_>,
    terms: &CloudTerms,
    genes: Genes,
    air: [f64; 3],
    threshold: f64,
) -> Vec<u32> {
    use cloudfit_histogram::srgb_code;
    let transmittance = air.map(|a| (-a * problem.air_distance).exp());
    let sky_per_cloud_pixel = problem.sky_per_cloud_pixel;
    (0..sky_per_cloud_pixel.len())
        .filter(|&i| {
            (0..3).any(|c| {
                let sky = sky_per_cloud_pixel[i][c];
                let seen = terms.seen_radiance(
                    i,
                    problem.sun_color[c] as f32,
                    genes.albedo as f32,
                    genes.ambient as f32,
                    sky,
                    transmittance[c] as f32,
                );
                let departure = (i32::from(srgb_code(seen)) - i32::from(srgb_code(sky))).abs();
                f64::from(departure) >= threshold
            })
        })
        .map(|i| i as u32)
        .collect()
}

/// Eq. 5 over every compared pixel at points the history names, each computed once.
struct Eq5Memo<'p> {
    objective: crate::Objective,
    evaluator: PixelEvaluator<'p>,
    panels: &'p PanelCache,
    known: HashMap<[u64; 6], f64>,
}

impl<'p> Eq5Memo<'p> {
    fn new(problem: &'p Problem<'_>, panels: &'p PanelCache) -> Self {
        let config = problem.config;
        Self {
            objective: super::objective_for(
                problem,
                None,
                config.air_search(),
                crate::Metric::Similarity,
            ),
            evaluator: PixelEvaluator::new(problem.samples, config.tuning.evaluator),
            panels,
            known: HashMap::new(),
        }
    }

    /// Eq. 5 at `genes` with the air extinctions `air`.
    fn at(&mut self, genes: Genes, air: [f64; 3]) -> f64 {
        let g = genes.to_array();
        let key = [g[0], g[1], g[2], air[0], air[1], air[2]].map(f64::to_bits);
        if let Some(&known) = self.known.get(&key) {
            return known;
        }
        self.panels.cover(&None);
        let terms = self.panels.terms(&self.evaluator, genes.extinction);
        let similarity = (0..3)
            .map(|c| {
                self.objective
                    .channel_similarity_at(&terms, genes.albedo, genes.ambient, c, air[c])
            })
            .sum::<f64>()
            / 3.0;
        self.known.insert(key, similarity);
        similarity
    }
}
