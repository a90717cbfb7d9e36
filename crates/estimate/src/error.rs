//! The crate's error type.

/// What can stop an estimate or a render.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EstimateError {
    /// A scene, params, photo or mask file is unusable.
    #[error(transparent)]
    Scene(#[from] cloudfit_scene::SceneError),
    /// The photo's sky or cloud could not be found.
    #[error("{path}: {source}")]
    Photo {
        /// The photo.
        path: String,
        /// What went wrong.
        #[source]
        source: cloudfit_atmosphere::photo::PhotoError,
    },
    /// The scene cannot be rendered as given.
    #[error("{0}")]
    Setup(String),
    /// The inputs do not fit together (sizes, masks, ranges).
    #[error("{0}")]
    Input(String),
    /// The convergence plot could not be drawn.
    #[error("{path}: {source}")]
    Plot {
        /// The plot's output file.
        path: String,
        /// What went wrong.
        #[source]
        source: cloudfit_plot::PlotError,
    },
    /// The genetic algorithm refused its configuration.
    #[error("search configuration: {0}")]
    Search(String),
}
