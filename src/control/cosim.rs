//! Streaming in virtual time over a modelled serial line: the streamer's core and a
//! simulated controller run in one thread on one clock, and every byte takes its time on
//! the wire (10 bits at the baud rate, each direction its own wire). Deterministic, and
//! much faster than real time; this is how throughput is measured.

use crate::control::streamer::{Event, StreamCore};
use std::collections::VecDeque;

/// A controller that runs on a given clock (the emulator implements it).
pub trait Device {
    /// Bytes that arrived at time `now`.
    fn receive(&mut self, now: f64, bytes: &[u8]);
    /// Runs up to `now`.
    fn advance(&mut self, now: f64);
    /// Bytes it sends.
    fn take_output(&mut self) -> Vec<u8>;
    /// True once the device has closed the link (nothing more goes either way).
    fn closed(&self) -> bool {
        false
    }
    /// True when nothing moves and nothing waits in it (after an abandoned stream, the
    /// machine runs on until then).
    fn quiet(&self) -> bool {
        true
    }
}

/// One direction of a serial line: bytes leave one after the other.
#[derive(Debug, Default)]
struct Wire {
    byte_time: f64,
    free_at: f64,
    queue: VecDeque<(f64, u8)>,
    busy: f64,
}

impl Wire {
    fn send(&mut self, now: f64, bytes: &[u8]) {
        for &b in bytes {
            let start = self.free_at.max(now);
            self.free_at = start + self.byte_time;
            self.busy += self.byte_time;
            self.queue.push_back((self.free_at, b));
        }
    }
    fn due(&mut self, now: f64) -> Vec<u8> {
        let mut out = Vec::new();
        while let Some(&(t, b)) = self.queue.front() {
            if t > now + 1e-12 {
                break;
            }
            out.push(b);
            self.queue.pop_front();
        }
        out
    }
    fn next_time(&self) -> Option<f64> {
        self.queue.front().map(|&(t, _)| t)
    }
}

/// What a virtual-time run measured.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VirtualRun {
    /// Virtual time at the end (s).
    pub elapsed: f64,
    /// Time from the first program byte on the wire to the last (s).
    pub streaming_s: f64,
    /// Program bytes sent.
    pub program_bytes: u64,
    /// Fraction of `streaming_s` the host-to-controller wire was carrying bytes.
    pub line_utilisation: f64,
    /// Seconds the host-to-controller wire was busy in all.
    pub tx_busy_s: f64,
    /// Seconds the controller-to-host wire was busy.
    pub rx_busy_s: f64,
    /// True when the run finished within its time limit.
    pub finished: bool,
    /// True when the sender was killed ([`VirtualLine::kill_at`]) before it finished.
    pub killed: bool,
}

/// The modelled serial line and how long a virtual-time run may go on.
#[derive(Debug, Clone, PartialEq)]
pub struct VirtualLine {
    /// Baud rate (8-N-1: 10 bits a byte).
    pub baud: u32,
    /// Virtual time the run starts at (a device that ran before keeps its clock).
    pub start_s: f64,
    /// Virtual seconds at most, from the start.
    pub limit_s: f64,
    /// Longest time between two looks at the device and the streamer.
    pub step_s: f64,
    /// Shortest time between two looks: bytes arriving closer together are delivered
    /// together (0: every byte on its own; a coarser value makes long runs cheaper).
    pub min_step_s: f64,
    /// Kill the sender at this virtual time (absolute): from then on nothing is polled or read, as
    /// when its process dies; bytes already on the wire still arrive, and the device runs
    /// on until it is quiet (or the limit), with only the journal left of the stream.
    pub kill_at: Option<f64>,
}

impl VirtualLine {
    /// A line at `baud` for at most `limit_s`, looked at every `step_s`.
    pub fn new(baud: u32, limit_s: f64, step_s: f64) -> VirtualLine {
        VirtualLine {
            baud,
            start_s: 0.0,
            limit_s,
            step_s,
            min_step_s: 0.0,
            kill_at: None,
        }
    }
}

/// Streams `core` to `device` over a serial line at `baud` (8-N-1) in virtual time, for at
/// most `limit_s` virtual seconds. `step_s` bounds the time between two looks at the
/// device and the streamer (their timers and motion).
pub fn run_virtual(
    core: &mut StreamCore,
    device: &mut dyn Device,
    baud: u32,
    limit_s: f64,
    step_s: f64,
    on_event: &mut dyn FnMut(&Event),
) -> VirtualRun {
    run_virtual_on(
        core,
        device,
        &VirtualLine::new(baud, limit_s, step_s),
        &mut |_, _, e| on_event(e),
    )
}

/// [`run_virtual`] on a described line: `on_event` sees every event with the core and the
/// virtual time, so it can journal and answer (a pause, a tool change) as an operator does;
/// the device may close the link ([`Device::closed`]: the core learns it as a lost link)
/// and the sender may be killed ([`VirtualLine::kill_at`]).
pub fn run_virtual_on(
    core: &mut StreamCore,
    device: &mut dyn Device,
    line: &VirtualLine,
    on_event: &mut dyn FnMut(&mut StreamCore, f64, &Event),
) -> VirtualRun {
    let byte_time = 10.0 / line.baud.max(1) as f64;
    let mut tx = Wire {
        byte_time,
        ..Default::default()
    };
    let mut rx = Wire {
        byte_time,
        ..Default::default()
    };
    let mut now = line.start_s;
    let mut first_line: Option<f64> = None;
    let mut last_line_end = 0.0;
    let mut program_bytes = 0u64;
    let mut finished = false;
    let mut killed = false;
    let mut closed = false;
    while now <= line.start_s + line.limit_s {
        let alive = !killed && !closed;
        let to_device = tx.due(now);
        if !to_device.is_empty() && !closed {
            device.receive(now, &to_device);
        }
        device.advance(now);
        let out = device.take_output();
        if !closed {
            rx.send(now, &out);
        }
        if !closed && device.closed() {
            closed = true;
            tx.queue.clear();
            rx.queue.clear();
            if !killed {
                core.link_lost("the controller closed the link");
            }
        }
        if killed {
            if device.quiet() && tx.queue.is_empty() {
                break;
            }
        } else {
            let to_host = rx.due(now);
            if !to_host.is_empty() && alive {
                core.receive(now, &to_host);
            }
            let sent_before = core.sent();
            let bytes = if alive { core.poll(now) } else { Vec::new() };
            let sent_after = core.sent();
            if !bytes.is_empty() {
                tx.send(now, &bytes);
            }
            if sent_after > sent_before {
                let n: usize = (sent_before..sent_after)
                    .filter_map(|i| core.line(i))
                    .map(|l| l.text.len() + 1)
                    .sum();
                program_bytes += n as u64;
                // The program bytes are the last `n` queued (real-time bytes go first).
                let start_of_these = tx.free_at - n as f64 * byte_time;
                first_line.get_or_insert(start_of_these);
                last_line_end = tx.free_at;
            }
            for ev in core.take_events() {
                on_event(core, now, &ev);
            }
            if core.outcome().is_some() {
                finished = true;
                break;
            }
            if line.kill_at.is_some_and(|t| now >= t) {
                killed = true;
                rx.queue.clear();
            }
        }
        let mut next = now + line.step_s;
        for t in [tx.next_time(), rx.next_time()].into_iter().flatten() {
            if t > now {
                next = next.min(t.max(now + line.min_step_s));
            }
        }
        now = next;
    }
    let streaming_s = first_line.map_or(0.0, |f| last_line_end - f);
    VirtualRun {
        elapsed: now,
        streaming_s,
        program_bytes,
        line_utilisation: if streaming_s > 0.0 {
            program_bytes as f64 * byte_time / streaming_s
        } else {
            0.0
        },
        tx_busy_s: tx.busy,
        rx_busy_s: rx.busy,
        finished,
        killed,
    }
}
