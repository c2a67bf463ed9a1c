//! The service: configuration, the solver worker pool, the job loops that claim jobs
//! from the store's queue with leases (`lease`; one runner per kind: `case`,
//! [`study`], `batch`), and start-up / shutdown. The HTTP layer sits above it.

mod batch;
mod case;
pub mod config;
pub mod events;
mod lease;
pub mod pool;
pub mod study;

pub use config::{BearerToken, DistributeStudies, ServiceConfig, SolverPriority};
pub use events::{Events, ServerEvent};

pub use lease::Wakes;
pub use pool::SolveFn;

use crate::store::{JobKind, Store, StoreError};
use pool::SolverPool;
use std::collections::HashMap;
use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::watch;
use tokio::task::JoinSet;

/// Why the service could not start or run.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("worker pool: {0}")]
    Pool(#[from] rayon::ThreadPoolBuildError),
    #[error("listener: {0}")]
    Io(#[from] std::io::Error),
    #[error("configuration: {0}")]
    Config(String),
}

/// Cancel flags of the jobs running in this process, by job id.
#[derive(Default)]
pub struct RunningJobs(Mutex<HashMap<String, Arc<AtomicBool>>>);

impl RunningJobs {
    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<AtomicBool>>> {
        self.0
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    pub fn register(&self, id: &str) -> Arc<AtomicBool> {
        let flag = Arc::new(AtomicBool::new(false));
        self.lock().insert(id.to_string(), flag.clone());
        flag
    }

    pub fn remove(&self, id: &str) {
        self.lock().remove(id);
    }

    /// Raise the cancel flag of `id` if it runs here.
    pub fn cancel(&self, id: &str) -> bool {
        self.lock()
            .get(id)
            .map(|f| f.store(true, Ordering::Relaxed))
            .is_some()
    }

    fn cancel_all(&self) {
        for flag in self.lock().values() {
            flag.store(true, Ordering::Relaxed);
        }
    }
}

/// Everything the HTTP layer and the job loops share.
pub struct ServiceState {
    pub store: Store,
    pub events: Events,
    pub config: ServiceConfig,
    pub running: RunningJobs,
    pub pool: SolverPool,
    /// One wake-up per kind, when a job of it is queued.
    pub wakes: Wakes,
    /// Identity of this process as a lease owner.
    pub owner: String,
    /// Queued and running jobs as last counted (refreshed every 200 ms), so `/healthz`
    /// answers without waiting on the database while the queue is busy.
    pub queue_counts: QueueCounts,
    /// Jobs this process holds (a suspect runs alone).
    pub claims: lease::Claims,
    /// Reads of large stored output (series, frames) at once; more wait.
    pub big_reads: tokio::sync::Semaphore,
    /// Permits of the previews computed at once (`config.max_previews`).
    pub previews: Arc<tokio::sync::Semaphore>,
    shutdown: watch::Receiver<bool>,
}

/// Job counts kept in memory for `/healthz`.
#[derive(Debug, Default)]
pub struct QueueCounts {
    pub queued: std::sync::atomic::AtomicI64,
    pub running: std::sync::atomic::AtomicI64,
}

/// PostgreSQL: wake a loop of the kind any process queued (`LISTEN`), so an idle worker
/// on any machine claims a new job at once rather than at its next poll (every 0.5 s).
async fn wake_on_notify(state: Arc<ServiceState>, mut listener: sqlx::postgres::PgListener) {
    loop {
        let note = tokio::select! {
            note = listener.recv() => note,
            _ = state.on_shutdown() => return,
        };
        match note {
            Ok(note) => match note.payload() {
                "case" => state.job_queued(JobKind::Case),
                "study" => state.job_queued(JobKind::Study),
                _ => state.wakes.all(),
            },
            Err(e) => {
                // The loops poll meanwhile; sqlx reconnects on the next recv.
                tracing::warn!(error = %e, "listening for queued jobs failed");
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        }
    }
}

/// Keep [`ServiceState::queue_counts`] fresh until shutdown.
async fn refresh_queue_counts(state: Arc<ServiceState>) {
    use std::sync::atomic::Ordering::Relaxed;
    let mut tick = tokio::time::interval(std::time::Duration::from_millis(200));
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = state.on_shutdown() => return,
        }
        if let Ok((queued, running)) = state.store.counts().await {
            state.queue_counts.queued.store(queued, Relaxed);
            state.queue_counts.running.store(running, Relaxed);
        }
    }
}

impl ServiceState {
    /// Whether shutdown has begun.
    pub fn shutting_down(&self) -> bool {
        *self.shutdown.borrow()
    }

    /// A job of `kind` was queued: wake one loop of that kind.
    pub fn job_queued(&self, kind: JobKind) {
        self.wakes.of(kind).notify_one();
    }

    /// Resolves when shutdown begins.
    pub fn on_shutdown(&self) -> impl Future<Output = ()> + Send + 'static {
        let mut rx = self.shutdown.clone();
        async move {
            let _ = rx.wait_for(|stop| *stop).await;
        }
    }
}

/// A started service: the state and its job loops.
pub struct Service {
    state: Arc<ServiceState>,
    stop: watch::Sender<bool>,
    tasks: JoinSet<()>,
}

impl Service {
    /// Open the store, take back jobs whose lease lapsed, start the solver pool, the case,
    /// batch and study loops (none with `--workers 0`) and the lease reaper.
    pub async fn start(config: ServiceConfig) -> Result<Service, ServiceError> {
        Self::start_with(config, Arc::new(pool::solve)).await
    }

    /// [`Service::start`] with the solver threads running cases with `solve`.
    pub async fn start_with(
        mut config: ServiceConfig,
        solve: Arc<SolveFn>,
    ) -> Result<Service, ServiceError> {
        config.token = config.resolve_token().map_err(ServiceError::Config)?;
        let store = Store::open(&config.database).await?;
        // Only jobs whose lease lapsed: others may be held by live processes elsewhere.
        let n = store.requeue_stale().await?;
        if n > 0 {
            tracing::info!(jobs = n, "re-queued jobs whose lease lapsed");
        }
        let pool = SolverPool::with_solver(
            config.worker_count(),
            config.budget(),
            config.solver_priority,
            solve,
        )?;
        let (stop, shutdown) = watch::channel(false);
        let state = Arc::new(ServiceState {
            store,
            events: Events::default(),
            running: RunningJobs::default(),
            wakes: Wakes::default(),
            owner: format!("catapult-{}", uuid::Uuid::new_v4()),
            pool,
            queue_counts: QueueCounts::default(),
            claims: lease::Claims::default(),
            big_reads: tokio::sync::Semaphore::new(BIG_READS),
            previews: Arc::new(tokio::sync::Semaphore::new(config.max_previews.max(1))),
            shutdown,
            config,
        });
        let mut tasks = JoinSet::new();
        if state.config.runs_jobs() {
            for _ in 0..state.pool.workers() {
                tasks.spawn(lease::job_loop(state.clone(), JobKind::Case, case::runner));
                tasks.spawn(lease::job_loop(
                    state.clone(),
                    JobKind::Batch,
                    batch::runner,
                ));
            }
            for _ in 0..state.config.study_runners.max(1) {
                tasks.spawn(lease::job_loop(
                    state.clone(),
                    JobKind::Study,
                    study::runner,
                ));
            }
        }
        if state.config.runs_jobs() {
            if let Some(listener) = state.store.listen_queued().await? {
                tasks.spawn(wake_on_notify(state.clone(), listener));
            }
        }
        tasks.spawn(lease::reaper(state.clone()));
        tasks.spawn(refresh_queue_counts(state.clone()));
        Ok(Service { state, stop, tasks })
    }

    pub fn state(&self) -> Arc<ServiceState> {
        self.state.clone()
    }

    /// Begin shutdown: the loops stop claiming and running jobs are asked to stop.
    pub fn begin_shutdown(&self) {
        self.shutdown_handle().begin();
    }

    /// What begins shutdown from elsewhere (the server's stop signal).
    pub fn shutdown_handle(&self) -> ShutdownHandle {
        ShutdownHandle {
            stop: self.stop.clone(),
            state: self.state.clone(),
        }
    }

    /// Stop: wait (up to 10 s) for the loops, then put this process's running jobs back
    /// into the queue.
    pub async fn shutdown(mut self) {
        self.begin_shutdown();
        let joined = tokio::time::timeout(Duration::from_secs(10), async {
            while self.tasks.join_next().await.is_some() {}
        })
        .await;
        if joined.is_err() {
            tracing::warn!("job loops did not stop in 10 s");
        }
        match self.state.store.release_owned(&self.state.owner).await {
            Ok(n) if n > 0 => tracing::info!(jobs = n, "returned running jobs to the queue"),
            Ok(_) => {}
            Err(e) => tracing::error!(error = %e, "could not return running jobs to the queue"),
        }
    }
}

/// Begins a [`Service`]'s shutdown; cheap to clone.
#[derive(Clone)]
pub struct ShutdownHandle {
    stop: watch::Sender<bool>,
    state: Arc<ServiceState>,
}

impl ShutdownHandle {
    /// The loops stop claiming and running jobs are asked to stop.
    pub fn begin(&self) {
        let _ = self.stop.send(true);
        self.state.running.cancel_all();
    }
}

/// Reads of large stored output served at once.
const BIG_READS: usize = 2;
