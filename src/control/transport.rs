//! Byte links to a controller: real serial ports and pseudo-terminals (through the
//! serialport crate) and an in-memory pair for tests. Every read takes an explicit
//! timeout; a vanished port is an error of kind [`ErrorKind::Device`], never a hang.

use crate::error::{Error, ErrorKind, Result};
use std::collections::VecDeque;
use std::io::{Read, Write};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// A bidirectional byte link.
pub trait Link: Send {
    /// Writes every byte (the controller side may drop what it has no room for).
    fn write_all(&mut self, bytes: &[u8]) -> Result<()>;
    /// Reads what is available into `buf`, waiting at most `timeout` for the first byte;
    /// `Ok(0)` when nothing came in time.
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize>;
    /// A name for messages (the port path).
    fn name(&self) -> String;
}

fn vanished(name: &str, e: &std::io::Error) -> Error {
    Error::new(ErrorKind::Device, format!("serial link {name} failed: {e}"))
        .hint("check the cable and that the controller is powered; the journal records what was acknowledged")
}

/// A serial port or pseudo-terminal opened through the serialport crate.
pub struct SerialLink {
    port: Box<dyn serialport::SerialPort>,
    name: String,
}

impl SerialLink {
    /// Opens `path` (a serial device or a pty's slave path) at `baud`, 8-N-1.
    pub fn open(path: &str, baud: u32) -> Result<SerialLink> {
        let port = serialport::new(path, baud)
            .timeout(Duration::from_millis(10))
            .open()
            .map_err(|e| {
                Error::new(ErrorKind::Device, format!("cannot open {path}: {e}")).hint(
                    "list ports with `swarf send --list-ports`; check permissions (dialout group)",
                )
            })?;
        Ok(SerialLink {
            port,
            name: path.to_string(),
        })
    }
    /// Wraps an already open port.
    pub fn from_port(port: Box<dyn serialport::SerialPort>, name: impl Into<String>) -> Self {
        SerialLink {
            port,
            name: name.into(),
        }
    }
}

impl Link for SerialLink {
    fn write_all(&mut self, bytes: &[u8]) -> Result<()> {
        let deadline = Instant::now() + Duration::from_secs(2);
        let mut rest = bytes;
        while !rest.is_empty() {
            match self.port.write(rest) {
                Ok(0) => {}
                Ok(n) => rest = &rest[n..],
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_micros(200))
                }
                Err(e) => return Err(vanished(&self.name, &e)),
            }
            if Instant::now() > deadline {
                return Err(Error::device(format!(
                    "writing to {} timed out (the link does not drain)",
                    self.name
                )));
            }
        }
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize> {
        self.port
            .set_timeout(timeout)
            .map_err(|e| Error::device(format!("{}: {e}", self.name)))?;
        match self.port.read(buf) {
            Ok(0) => Err(Error::device(format!("{} was closed", self.name))),
            Ok(n) => Ok(n),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                Ok(0)
            }
            Err(e) => Err(vanished(&self.name, &e)),
        }
    }

    fn name(&self) -> String {
        self.name.clone()
    }
}

/// The serial ports the system knows, as (path, description).
pub fn list_ports() -> Result<Vec<(String, String)>> {
    let ports = serialport::available_ports()
        .map_err(|e| Error::device(format!("cannot list serial ports: {e}")))?;
    Ok(ports
        .into_iter()
        .map(|p| {
            let desc = match p.port_type {
                serialport::SerialPortType::UsbPort(u) => {
                    let mut d = format!("USB {:04x}:{:04x}", u.vid, u.pid);
                    for part in [u.product, u.manufacturer].into_iter().flatten() {
                        d.push(' ');
                        d.push_str(&part);
                    }
                    d
                }
                serialport::SerialPortType::PciPort => "PCI".into(),
                serialport::SerialPortType::BluetoothPort => "Bluetooth".into(),
                serialport::SerialPortType::Unknown => String::new(),
            };
            (p.port_name, desc)
        })
        .collect())
}

/// A pseudo-terminal: the master end for the emulator, the slave's path for a sender.
pub struct Pty {
    /// The master end (the controller's side).
    pub master: SerialLink,
    /// The slave end, kept open so the master does not see a hang-up between clients.
    pub slave: serialport::TTYPort,
    /// Path of the slave device, to be opened by any sender.
    pub path: String,
}

impl Pty {
    /// Opens a new pseudo-terminal pair.
    pub fn open() -> Result<Pty> {
        let (master, slave) = serialport::TTYPort::pair()
            .map_err(|e| Error::device(format!("cannot open a pseudo-terminal: {e}")))?;
        let path = slave
            .name()
            .ok_or_else(|| Error::device("the pseudo-terminal has no path"))?;
        Ok(Pty {
            master: SerialLink::from_port(Box::new(master), "pty master"),
            slave,
            path,
        })
    }
}

use serialport::SerialPort as _;

#[derive(Default)]
struct Pipe {
    bytes: VecDeque<u8>,
    closed: bool,
}

type SharedPipe = Arc<(Mutex<Pipe>, Condvar)>;

/// One end of an in-memory link (see [`memory_pair`]).
pub struct MemoryLink {
    rx: SharedPipe,
    tx: SharedPipe,
    name: String,
}

/// Two connected in-memory ends: what one writes, the other reads.
pub fn memory_pair() -> (MemoryLink, MemoryLink) {
    let a: SharedPipe = Arc::default();
    let b: SharedPipe = Arc::default();
    (
        MemoryLink {
            rx: a.clone(),
            tx: b.clone(),
            name: "memory:a".into(),
        },
        MemoryLink {
            rx: b,
            tx: a,
            name: "memory:b".into(),
        },
    )
}

impl MemoryLink {
    /// Closes both directions, as an unplugged cable: the other end's reads fail once it
    /// has read what was already delivered.
    pub fn close(&self) {
        for p in [&self.rx, &self.tx] {
            if let Ok(mut g) = p.0.lock() {
                g.closed = true;
            }
            p.1.notify_all();
        }
    }
}

impl Drop for MemoryLink {
    fn drop(&mut self) {
        self.close();
    }
}

impl Link for MemoryLink {
    fn write_all(&mut self, bytes: &[u8]) -> Result<()> {
        let (m, c) = &*self.tx;
        let mut g = m
            .lock()
            .map_err(|_| Error::device("memory link poisoned"))?;
        if g.closed {
            return Err(Error::device(format!("{} was closed", self.name)));
        }
        g.bytes.extend(bytes);
        c.notify_all();
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize> {
        let (m, c) = &*self.rx;
        let deadline = Instant::now() + timeout;
        let mut g = m
            .lock()
            .map_err(|_| Error::device("memory link poisoned"))?;
        loop {
            if !g.bytes.is_empty() {
                let n = buf.len().min(g.bytes.len());
                for (i, b) in g.bytes.drain(..n).enumerate() {
                    buf[i] = b;
                }
                return Ok(n);
            }
            if g.closed {
                return Err(Error::device(format!("{} was closed", self.name)));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(0);
            }
            g = c
                .wait_timeout(g, deadline - now)
                .map_err(|_| Error::device("memory link poisoned"))?
                .0;
        }
    }

    fn name(&self) -> String {
        self.name.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_pair_carries_bytes_both_ways_and_times_out() {
        let (mut a, mut b) = memory_pair();
        a.write_all(b"G1X1\n").unwrap();
        let mut buf = [0u8; 16];
        let n = b.read(&mut buf, Duration::from_millis(50)).unwrap();
        assert_eq!(&buf[..n], b"G1X1\n");
        assert_eq!(a.read(&mut buf, Duration::from_millis(5)).unwrap(), 0);
        b.write_all(b"ok\r\n").unwrap();
        drop(b);
        let n = a.read(&mut buf, Duration::from_millis(50)).unwrap();
        assert_eq!(&buf[..n], b"ok\r\n");
        assert!(a.read(&mut buf, Duration::from_millis(5)).is_err());
    }

    #[test]
    fn pty_round_trip() {
        let mut pty = Pty::open().unwrap();
        let mut client = SerialLink::open(&pty.path, 115_200).unwrap();
        client.write_all(b"?").unwrap();
        let mut buf = [0u8; 8];
        let deadline = Instant::now() + Duration::from_secs(2);
        let mut n = 0;
        while n == 0 && Instant::now() < deadline {
            n = pty
                .master
                .read(&mut buf, Duration::from_millis(20))
                .unwrap();
        }
        assert_eq!(&buf[..n], b"?");
        pty.master.write_all(b"ok\r\n").unwrap();
        let mut got = Vec::new();
        while got.len() < 4 && Instant::now() < deadline {
            let n = client.read(&mut buf, Duration::from_millis(20)).unwrap();
            got.extend_from_slice(&buf[..n]);
        }
        assert_eq!(got, b"ok\r\n");
        let _ = &pty.slave;
    }
}
