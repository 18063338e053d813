//! The node's ROS 2 input subscriptions (`pump`, `note`), counting what they lose.
//!
//! The subscriptions keep the last 10 samples (keep-last 10, as rclcpp's and rclpy's
//! default). A writer that outruns the node's loop overwrites samples the node has not
//! taken yet, and DDS says nothing of it. Each sample carries its writer's GUID and its
//! sequence number (one more per sample the writer writes), so the numbers that the
//! taken samples of one writer skip are the samples the node never got: overwritten in
//! its history, or given up by the writer itself (a keep-last writer that evicted them
//! before they were acknowledged sends a GAP). That is DDS's "sample lost" rule. They are
//! counted per input as `sequence gap` ([`Status::inputs`](crate::node::Status),
//! `/diagnostics`). A sample that cannot be decoded still takes its number (the vendored
//! ros2-client's `take_identified` says whose it was), so it counts as rejected, not lost.
//!
//! The first sample the node takes from a writer only sets where counting starts: a
//! volatile subscription never sees what a writer sent before it matched, and those are
//! not the node's losses. The cost is that what a writer loses between matching and the
//! node's first take of it is not counted.

use ros2_client::{Gid, Subscription};
use serde::de::DeserializeOwned;

use crate::node::inputs::SequenceGaps;
use crate::node::{Inbox, Input, Rejection};

/// What the node's ROS 2 subscriptions call their inputs lost before they were taken.
pub const SEQUENCE_GAP: &str = "sequence gap";

/// A subscription whose lost samples are counted.
pub struct CountedSubscription<M> {
    subscription: Subscription<M>,
    gaps: SequenceGaps<Gid>,
}

impl<M> From<Subscription<M>> for CountedSubscription<M> {
    fn from(subscription: Subscription<M>) -> Self {
        Self {
            subscription,
            gaps: SequenceGaps::default(),
        }
    }
}

impl<M: 'static + DeserializeOwned> CountedSubscription<M> {
    /// Takes every sample there is: each writer's lost samples go to `inbox` as dropped,
    /// each taken one through `validate` (a malformed one as rejected), all under
    /// `source`.
    pub fn poll(
        &mut self,
        inbox: &mut Inbox,
        source: &str,
        validate: impl Fn(&str, M) -> Result<Input, Rejection>,
    ) {
        while let Some((writer, sn, result)) = self.subscription.take_identified() {
            // RustDDS hands each writer's samples over in order, once each; a number
            // that repeats (a writer forgotten and matched again) counts nothing.
            let sn = u64::try_from(sn).unwrap_or(0);
            if let Ok(lost) = self.gaps.observe(&writer, sn, None) {
                inbox.dropped(source, SEQUENCE_GAP, lost);
            }
            match result {
                Ok(Some((m, _))) => inbox.offer_counted(source, validate(source, m)),
                Ok(None) => inbox.reject(Rejection::new(source, "malformed: no value (a dispose)")),
                Err(e) => inbox.reject(Rejection::new(source, format!("malformed: {e:?}"))),
            }
        }
    }
}
