//! Machine control: the Grbl 1.1 protocol, the streamer, the links it runs on and the job
//! journal that makes a stopped job resumable.
//!
//! Architecture invariants: `control` never interprets G-code beyond classifying lines
//! (motion or not, dwell time) — pre-flight checks and resume state come from `gcode`;
//! every wait is bounded by an explicit timeout; real-time bytes never wait behind lines.

pub mod commands;
pub mod cosim;
pub mod driver;
pub mod eta;
pub mod heightmap;
pub mod journal;
pub mod live;
pub mod prepare;
pub mod probe;
pub mod procedure;
pub mod program;
pub mod protocol;
pub mod session;
pub mod session_core;
pub mod settings;
pub mod source;
pub mod streamer;
pub mod transport;

pub use driver::{Session, SessionHandle};
pub use journal::{Journal, JournalState, Record};
pub use live::{LiveState, Snapshot};
pub use procedure::{Procedure, Reply, Script, Seen, Step};
pub use program::{Program, ProgramLine};
pub use protocol::{MachineState, Response, StatusReport};
pub use session_core::{Request, RequestId, SessionConfig, SessionCore, SessionEvent};
pub use source::{LineSource, ProgramSource, ReaderSource};
pub use streamer::{Command, Event, Fault, Outcome, StreamConfig, StreamCore, Summary};
pub use transport::{memory_pair, Link, MemoryLink, Pty, SerialLink};
