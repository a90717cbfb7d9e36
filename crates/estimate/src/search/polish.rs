//! The polish of the histogram search: from the refinement's point, eq. 5 itself (the measure
//! the paper maximises) maximised nearby by Nelder-Mead, each channel's air extinction searched
//! for it around the refinement's. The refinement's distance (the earth mover's) finds the
//! basin and points along its flat floor; near the floor's end the two measures part by a
//! fraction of a percent, and the estimate is the one eq. 5 prefers.

use super::refine::Refined;
use super::terms::{PanelCache, TermCache};
use super::{Genes, HistoryEntry, Phase, Problem, Progress, objective_for};
use crate::pixel_rays::PixelEvaluator;
use crate::{Evaluation, Metric};

/// How far, each side, the polish searches each channel's air extinction from where the
/// refinement left it.
const AIR_HALF_WIDTH: f64 = 0.05;

/// How far, in steps of the genes' grid along each axis, the polish may move from the
/// refinement's point.
const POLISH_REACH_STEPS: f64 = 4.0;

/// What the polish found: the genes, eq. 5 there with the air extinctions that give it, and the
/// evaluations spent.
pub(super) struct Polished {
    pub genes: Genes,
    pub evaluation: Evaluation,
    pub evaluations: usize,
}

/// Polishes `refined` (its genes and air) on every compared pixel for at most
/// `config.tuning.polish_evaluations` evaluations; the history's step numbers continue from `steps`.
pub(super) fn run(
    problem: &Problem<'_>,
    refined: &Refined,
    full_cache: &mut TermCache<'_>,
    panels: &PanelCache,
    steps: usize,
    history: &mut Vec<HistoryEntry>,
    progress: &mut dyn FnMut(&Progress),
) -> Polished {
    let config = problem.config;
    let objective = objective_for(problem, None, config.air_search(), Metric::Similarity);
    let evaluator = PixelEvaluator::new(problem.samples, config.tuning.evaluator);
    panels.cover(&None);
    let ranges = problem.ranges();
    let air_start = refined.air_extinction;
    let evaluate = |genes: Genes, cache: &mut TermCache<'_>, exact: bool| -> Evaluation {
        let terms = if exact {
            cache.get(genes.extinction)
        } else {
            std::sync::Arc::new(panels.terms(&evaluator, genes.extinction))
        };
        let per_channel = [0, 1, 2].map(|c| {
            objective.best_air_near(
                &terms,
                genes.albedo,
                genes.ambient,
                c,
                air_start[c],
                AIR_HALF_WIDTH,
                crate::transport::AIR_TOLERANCE,
            )
        });
        let mut evaluation = Evaluation {
            similarity: 0.0,
            channel_similarity: per_channel.map(|(_, similarity)| similarity),
            air_extinction: per_channel.map(|(air, _)| air),
        };
        evaluation.similarity = evaluation.channel_similarity.iter().sum::<f64>() / 3.0;
        evaluation
    };
    let to_genes = |x: &[f64; 3]| {
        Genes::from_array(
            [0, 1, 2].map(|a| ranges[a].clamp(ranges[a].min + x[a] * ranges[a].width())),
        )
    };
    let start = refined.genes.to_array();
    let x0: [f64; 3] =
        std::array::from_fn(|a| (start[a] - ranges[a].min) / ranges[a].width().max(1e-300));
    let evaluations = std::cell::Cell::new(0usize);
    let mut best: (Genes, Evaluation) = (refined.genes, evaluate(refined.genes, full_cache, true));
    let mut f = |x: &[f64; 3]| -> f64 {
        evaluations.set(evaluations.get() + 1);
        let genes = to_genes(x);
        let evaluation = evaluate(genes, full_cache, false);
        if evaluation.similarity > best.1.similarity {
            best = (genes, evaluation);
        }
        -evaluation.similarity
    };
    // A simplex of one step of the genes' grid along each axis (fixed ranges stay put), kept
    // within a few steps of the refinement's point: eq. 5 is flat where the refinement's
    // distance is, and the polish only settles where on the floor it peaks.
    let step = problem.grid_step();
    let reach = POLISH_REACH_STEPS * step;
    let movable = ranges.map(|r| r.width() > 0.0);
    let first = (x0, f(&x0));
    let mut simplex = crate::simplex::axis_simplex(first, step, movable, &mut f);
    let mut iteration = 0;
    crate::simplex::minimise(
        &mut simplex,
        &mut f,
        &|x: [f64; 3]| {
            std::array::from_fn(|a| x[a].clamp((x0[a] - reach).max(0.0), (x0[a] + reach).min(1.0)))
        },
        config.tuning.refine_tolerance * 0.1,
        &mut |_, value| {
            if evaluations.get() >= config.tuning.polish_evaluations {
                return false;
            }
            iteration += 1;
            let step = (steps + iteration, evaluations.get());
            record_step(problem, step, -value, history, progress);
            true
        },
    );
    // The winner scored again with exactly summed terms (the panels' are interpolated).
    let (genes, _) = best;
    let evaluation = evaluate(genes, full_cache, true);
    Polished {
        genes,
        evaluation,
        evaluations: evaluations.get() + 2,
    }
}

/// One polish step in the history and the progress: `step` is the history's step number and
/// the evaluations so far, `similarity` the best eq. 5.
fn record_step(
    problem: &Problem<'_>,
    (generation, evaluations): (usize, usize),
    similarity: f64,
    history: &mut Vec<HistoryEntry>,
    progress: &mut dyn FnMut(&Progress),
) {
    history.push(HistoryEntry {
        seconds: problem.start.elapsed().as_secs_f64(),
        generation,
        best: similarity,
        mean: f64::NAN,
        own: f64::NAN,
        phase: Phase::Polish,
    });
    progress(&Progress {
        phase: Phase::Polish,
        step: evaluations,
        total: problem.config.tuning.polish_evaluations,
        best: similarity,
    });
}
