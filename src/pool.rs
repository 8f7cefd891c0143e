//! Whether set-up work may spread over threads.
//!
//! Rendering is parallel by strips (`render::render`); the work before the first
//! strip — reading a large teaset, transforming and checking positions, the
//! patch table, the Reyes hider's binning — is parallel only when it is called
//! on a rayon pool of more than one worker. The CLI loads the scene on a pool of
//! `--threads` workers, and `render::render` builds its pool before the set-up
//! and runs that on it; a library caller on no pool, or `--threads 1`, gets the
//! same results serially (each parallel step is written to give the same bits).

/// Is the caller a worker of a rayon pool of more than one thread?
pub(crate) fn on_pool() -> bool {
    rayon::current_thread_index().is_some() && rayon::current_num_threads() > 1
}
