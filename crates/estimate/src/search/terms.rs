//! The cloud terms a search evaluates, cached per extinction, and the term panels they are read
//! from.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use cloudfit_integrator::{CloudTerms, PANEL_NODES, PANEL_RATIO, TermPanel};

use crate::pixel_rays::PixelEvaluator;

/// The cloud terms of every extinction evaluated so far, shared by the individuals.
pub(super) struct TermCache<'a> {
    evaluator: PixelEvaluator<'a>,
    terms: HashMap<u64, Arc<CloudTerms>>,
    /// Where the sun term is read from instead of summed, if anywhere.
    panels: Option<PanelCache>,
}

impl<'a> TermCache<'a> {
    pub(super) fn new(evaluator: PixelEvaluator<'a>) -> Self {
        Self {
            evaluator,
            terms: HashMap::new(),
            panels: None,
        }
    }

    /// A cache that reads the sun term from term panels over the evaluator's pixels.
    pub(super) fn with_panels(evaluator: PixelEvaluator<'a>) -> Self {
        Self {
            panels: Some(PanelCache::new(true)),
            ..Self::new(evaluator)
        }
    }

    /// The terms at `extinction`, computed on first use.
    pub(super) fn get(&mut self, extinction: f64) -> Arc<CloudTerms> {
        let (evaluator, panels) = (&self.evaluator, &self.panels);
        self.terms
            .entry(extinction.to_bits())
            .or_insert_with(|| {
                Arc::new(match panels {
                    Some(panels) => panels.terms(evaluator, extinction),
                    None => evaluator.terms(extinction),
                })
            })
            .clone()
    }

    /// How many distinct extinctions have been computed.
    pub(super) fn len(&self) -> usize {
        self.terms.len()
    }
}

/// The [`TermPanel`]s a refinement has made, one per extinction interval `[r^k, r^(k+1)]` of
/// ratio `r` = [`PANEL_RATIO`]: every Nelder-Mead step moves the extinction, and reading the sun
/// term from a panel costs [`PANEL_NODES`] multiply-adds a pixel where summing its samples again
/// costs hundreds of exponentials.
///
/// The panels hold the pixels of one subset: starts and rounds that compare the same pixels
/// share them, and a refinement over other pixels empties the cache first. Starts refined at
/// the same time over the same pixels share it too; a panel depends on its interval alone, so
/// which start makes it does not change it.
pub(super) struct PanelCache {
    enabled: bool,
    /// The subset the panels cover (`None`: every compared pixel).
    subset: Mutex<Option<Vec<u32>>>,
    panels: Mutex<HashMap<i64, Arc<OnceLock<TermPanel>>>>,
}

/// The value behind `mutex`, also when a thread panicked while holding it (the caches it guards
/// hold only finished entries).
fn locked<T>(mutex: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    mutex
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl PanelCache {
    pub(super) fn new(enabled: bool) -> Self {
        Self {
            enabled,
            subset: Mutex::new(None),
            panels: Mutex::new(HashMap::new()),
        }
    }

    /// Keeps the panels if they cover `subset`, else empties the cache for it.
    pub(super) fn cover(&self, subset: &Option<Vec<u32>>) {
        let mut covered = locked(&self.subset);
        if &*covered != subset {
            covered.clone_from(subset);
            locked(&self.panels).clear();
        }
    }

    /// The terms at `extinction`: from its panel (made on first use) when enabled and the
    /// extinction is positive, summed exactly otherwise.
    pub(super) fn terms(&self, evaluator: &PixelEvaluator<'_>, extinction: f64) -> CloudTerms {
        if !(self.enabled && extinction > 0.0 && extinction.is_finite()) {
            return evaluator.terms(extinction);
        }
        let ends = |index: i64| {
            let lo = PANEL_RATIO.powf(index as f64);
            (lo, lo * PANEL_RATIO)
        };
        let mut index = (extinction.ln() / PANEL_RATIO.ln()).floor() as i64;
        // The logarithm's rounding may put the extinction a hair outside its interval.
        if extinction < ends(index).0 {
            index -= 1;
        } else if extinction > ends(index).1 {
            index += 1;
        }
        let cell = locked(&self.panels).entry(index).or_default().clone();
        let panel = match cell.get() {
            Some(panel) => panel,
            None => {
                // Made without holding anything: a start never waits for another (two that
                // need a new panel at once both make it, the same values).
                let (lo, hi) = ends(index);
                let made = evaluator.panel(lo, hi, PANEL_NODES);
                cell.get_or_init(|| made)
            }
        };
        evaluator.terms_from_panel(panel, extinction)
    }
}
