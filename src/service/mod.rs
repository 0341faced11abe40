//! The HTTP service: API, job store, workers, configuration (DESIGN §4). PLACEHOLDER.

/// `meshmend serve` arguments (each also an environment variable).
#[derive(clap::Args, Debug, Clone)]
pub struct ServeArgs {}

/// Runs the server until SIGTERM/SIGINT. Returns a message on a fatal start-up error.
pub fn serve(_args: ServeArgs) -> Result<(), String> {
    Err("the service is not implemented yet".into())
}
