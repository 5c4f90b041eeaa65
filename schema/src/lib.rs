//! `schema` owns every byte beed writes for users: step and episode types, spaces, the on-disk
//! dataset layout (raw MCAP per episode, immutable LeRobot v3.0 Parquet versions with manifests),
//! and the reader that training pipelines use.

pub mod spec;

pub use spec::{EnvSpec, FeatureSpec, ImageSpec};
