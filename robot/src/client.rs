//! A blocking client of the bridge protocol: each call has a timeout and a bounded number of
//! tries; a bridge that stops answering becomes [`EnvError::NeedsHuman`], which pauses the run.
//! It owns a single-threaded tokio runtime, so it works from the collection thread.

use super::proto::panda_bridge_client::PandaBridgeClient;
use super::proto::*;
use env_api::EnvError;
use std::future::Future;
use std::time::Duration;
use tonic::transport::{Channel, Endpoint};

/// The protocol version this client speaks (`HealthReply.protocol_version`).
pub const PROTOCOL_VERSION: u32 = 1;

/// Largest reply accepted from a bridge, bytes.
pub const MAX_REPLY_BYTES: usize = 64 << 20;

/// A connection to one bridge.
pub struct BridgeClient {
    rt: tokio::runtime::Runtime,
    client: PandaBridgeClient<Channel>,
    uri: String,
    timeout: Duration,
    attempts: u32,
    /// Whether any call has been answered: before that, silence means "not running", not
    /// "went away".
    answered: bool,
}

impl BridgeClient {
    /// Prepares a connection (made lazily, re-made after failures) with per-call `timeout`
    /// and `attempts` tries.
    pub fn new(uri: &str, timeout: Duration, attempts: u32) -> Result<Self, EnvError> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| EnvError::Robot(format!("starting the bridge client runtime: {e}")))?;
        let endpoint = Endpoint::from_shared(uri.to_string())
            .map_err(|e| {
                EnvError::Robot(format!(
                    "robot.bridge '{uri}' is not an address ({e}): use host:port"
                ))
            })?
            .connect_timeout(Duration::from_secs(1))
            .tcp_nodelay(true);
        let channel = {
            let _guard = rt.enter();
            endpoint.connect_lazy()
        };
        Ok(Self {
            rt,
            // Camera frames ride on replies: allow full-HD RGB and more (tonic's default is 4 MiB).
            client: PandaBridgeClient::new(channel).max_decoding_message_size(MAX_REPLY_BYTES),
            uri: uri.to_string(),
            timeout,
            attempts,
            answered: false,
        })
    }

    /// The bridge address.
    pub fn uri(&self) -> &str {
        &self.uri
    }

    /// Calls `f` until it answers, at most `attempts` times, each within `timeout`.
    fn call<T, Fut>(
        &mut self,
        what: &str,
        timeout: Duration,
        mut f: impl FnMut(PandaBridgeClient<Channel>) -> Fut,
    ) -> Result<T, EnvError>
    where
        Fut: Future<Output = Result<tonic::Response<T>, tonic::Status>>,
    {
        let mut last = String::new();
        for attempt in 0..self.attempts {
            if attempt > 0 {
                std::thread::sleep(Duration::from_millis(25 * attempt as u64));
            }
            let fut = f(self.client.clone());
            match self
                .rt
                .block_on(async { tokio::time::timeout(timeout, fut).await })
            {
                Ok(Ok(r)) => {
                    if attempt > 0 {
                        tracing::warn!(
                            call = what,
                            tries = attempt + 1,
                            "bridge answered after retries"
                        );
                    }
                    self.answered = true;
                    return Ok(r.into_inner());
                }
                Ok(Err(s)) if s.code() == tonic::Code::FailedPrecondition => {
                    // The robot's state forbids it (e.g. a reset still running).
                    return Err(EnvError::NeedsHuman(format!(
                        "the bridge at {} cannot do {what} now: {}",
                        self.uri,
                        s.message()
                    )));
                }
                Ok(Err(s)) if !retryable(s.code()) => {
                    return Err(EnvError::Robot(format!(
                        "the bridge refused {what}: {} ({:?})",
                        s.message(),
                        s.code()
                    )));
                }
                Ok(Err(s)) => last = format!("{:?}: {}", s.code(), s.message()),
                Err(_) => last = format!("no reply within {} ms", timeout.as_millis()),
            }
            tracing::warn!(call = what, attempt = attempt + 1, error = %last, "bridge call failed");
        }
        if !self.answered {
            return Err(EnvError::Robot(format!(
                "cannot reach the bridge at {} ({last}, {} tries): is it running? Start it on \
                 the robot PC (robot/bridge/README.md) and check robot.bridge",
                self.uri, self.attempts
            )));
        }
        Err(EnvError::NeedsHuman(format!(
            "the bridge at {} did not answer {what} in {} tries (last: {last}); its watchdog \
             stops the arm on its own. Check the bridge process and the network, then resume \
             the run",
            self.uri, self.attempts
        )))
    }

    /// `Health`.
    pub fn health(&mut self) -> Result<HealthReply, EnvError> {
        self.call("Health", self.timeout, |mut c| async move {
            c.health(HealthRequest {}).await
        })
    }

    /// `GetState`.
    pub fn get_state(&mut self, want_image: bool) -> Result<StateReply, EnvError> {
        self.call("GetState", self.timeout, |mut c| async move {
            c.get_state(GetStateRequest { want_image }).await
        })
    }

    /// `Step`; retries reuse `req.seq`, which the bridge applies at most once.
    pub fn step(&mut self, req: StepRequest) -> Result<StateReply, EnvError> {
        self.call("Step", self.timeout, |mut c| {
            let r = req;
            async move { c.step(r).await }
        })
    }

    /// `Reset` (a joint motion: allowed `timeout`). Tried at most twice: a reset that timed out
    /// may still be moving the arm, and a third one would only queue behind it.
    pub fn reset(&mut self, req: ResetRequest, timeout: Duration) -> Result<StateReply, EnvError> {
        let attempts = self.attempts;
        self.attempts = attempts.min(2);
        let r = self.call("Reset", timeout, |mut c| {
            let r = req.clone();
            async move { c.reset(r).await }
        });
        self.attempts = attempts;
        r
    }

    /// `Recover`.
    pub fn recover(&mut self) -> Result<RecoverReply, EnvError> {
        self.call(
            "Recover",
            self.timeout.max(Duration::from_secs(3)),
            |mut c| async move { c.recover(RecoverRequest {}).await },
        )
    }

    /// `Stop`.
    pub fn stop(&mut self) -> Result<StateReply, EnvError> {
        self.call("Stop", self.timeout, |mut c| async move {
            c.stop(StopRequest {}).await
        })
    }
}

/// Transport trouble is retried; a bridge that answers with an error meant it.
fn retryable(code: tonic::Code) -> bool {
    matches!(
        code,
        tonic::Code::Unavailable
            | tonic::Code::DeadlineExceeded
            | tonic::Code::Unknown
            | tonic::Code::Cancelled
            | tonic::Code::ResourceExhausted
    )
}
