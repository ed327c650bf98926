//! Writers for run output: the diagnostics CSV and the escape log.
//!
//! Every row is flushed when written, so a run that stops (blow-up, Ctrl-C,
//! crash) leaves complete, readable files behind.

use std::io::{self, Write};

use crate::math::Vector;
use crate::sim::{Escape, EscapeRoute, Sample};

/// Column names of `diagnostics.csv`, in order (SI units).
pub const DIAGNOSTICS_HEADER: &str = "step,time,kinetic,potential,elastic,dissipated,total,max_overlap,max_overlap_rel,contacts,particles,escaped";

/// Writes [`Sample`]s as CSV rows. Floats use Rust's shortest round-trip
/// representation in exponent form (`6.3774e-2`), so the file holds the
/// exact f64 values.
pub struct DiagnosticsWriter<W: Write> {
    w: W,
}

impl<W: Write> DiagnosticsWriter<W> {
    /// Writes the header line.
    pub fn new(mut w: W) -> io::Result<Self> {
        writeln!(w, "{DIAGNOSTICS_HEADER}")?;
        w.flush()?;
        Ok(Self { w })
    }

    /// Writes and flushes one row.
    pub fn write(&mut self, s: &Sample) -> io::Result<()> {
        let e = &s.energies;
        writeln!(
            self.w,
            "{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{},{}",
            s.step,
            s.time,
            e.kinetic,
            e.potential,
            e.elastic,
            e.dissipated,
            e.total(),
            s.max_overlap,
            s.max_overlap_rel,
            s.contacts,
            s.particles,
            s.escaped
        )?;
        self.w.flush()
    }
}

/// Column names of `escapes.csv`.
pub const ESCAPES_HEADER: &str = "id,step,time,x,y,z,vx,vy,vz,through";

/// Writes the escape log (`through` is `box` or `wall N`).
pub fn write_escapes<W: Write, V: Vector>(mut w: W, escapes: &[Escape<V>]) -> io::Result<()> {
    writeln!(w, "{ESCAPES_HEADER}")?;
    for e in escapes {
        let [x, y, z] = e.pos.to_array3();
        let [vx, vy, vz] = e.vel.to_array3();
        let through = match e.through {
            EscapeRoute::Box => "box".to_string(),
            EscapeRoute::Wall(k) => format!("wall {k}"),
        };
        writeln!(
            w,
            "{},{},{:e},{x:e},{y:e},{z:e},{vx:e},{vy:e},{vz:e},{through}",
            e.id, e.step, e.time
        )?;
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Energies;

    #[test]
    fn rows_round_trip_exactly() {
        let s = Sample {
            step: 7,
            time: 0.1 + 0.2,
            energies: Energies {
                kinetic: 1.0 / 3.0,
                potential: -2.5e-7,
                elastic: 0.0,
                dissipated: 1e-300,
            },
            max_overlap: 3e-5,
            max_overlap_rel: 0.006,
            contacts: 4,
            particles: 10,
            escaped: 1,
        };
        let mut buf = Vec::new();
        DiagnosticsWriter::new(&mut buf).unwrap().write(&s).unwrap();
        let text = String::from_utf8(buf).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap(), DIAGNOSTICS_HEADER);
        let row: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(row.len(), 12);
        assert_eq!(row[1].parse::<f64>().unwrap(), 0.1 + 0.2);
        assert_eq!(row[2].parse::<f64>().unwrap(), 1.0 / 3.0);
        assert_eq!(row[6].parse::<f64>().unwrap(), s.energies.total());
    }
}
