//! From a model or a drawing to a job: machining features ([`features`]) and the process
//! plan made from them.

pub mod features;
pub mod recognise;
