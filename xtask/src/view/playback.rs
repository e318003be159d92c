//! Playing a machining job: where the program is after some wall time at
//! a speed (moves per second, or the feed rates' real time), as a position
//! along the program's moves. Pure functions of the moves; the viewer
//! shows the volumes before the position and the tool at it.

use gcode_job::{Move, MoveKind};
use grid::glam::DVec3;

/// The rate rapids (`G0`) run at in real time, mm/min: the program does
/// not say, a machine's is of this order.
pub const RAPID_MM_PER_MIN: f64 = 10_000.0;

/// A feed move without a feed rate (`F` never given) runs at this, mm/min.
pub const UNKNOWN_FEED_MM_PER_MIN: f64 = 1_000.0;

/// How fast the program plays.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Speed {
    /// Moves per second of wall time.
    Moves(f64),
    /// The moves' own durations: length over feed rate (rapids at
    /// [`RAPID_MM_PER_MIN`]).
    RealTime,
}

/// Seconds move `m` takes in real time.
fn seconds(m: &Move) -> f64 {
    let rate = match m.kind {
        MoveKind::Rapid => RAPID_MM_PER_MIN,
        _ if m.feed > 0.0 => m.feed,
        _ => UNKNOWN_FEED_MM_PER_MIN,
    };
    (m.to - m.from).length() / rate * 60.0
}

/// The position `dt` seconds of wall time after `pos` (moves done, the
/// fraction the part of the current one), at most `moves.len()`.
pub fn advance(moves: &[Move], pos: f64, dt: f64, speed: Speed) -> f64 {
    let end = moves.len() as f64;
    match speed {
        Speed::Moves(v) => (pos + v.max(0.0) * dt.max(0.0)).min(end),
        Speed::RealTime => {
            let (mut pos, mut left) = (pos.clamp(0.0, end), dt.max(0.0));
            while pos < end && left > 0.0 {
                let k = pos.floor() as usize;
                let s = seconds(&moves[k]);
                let rest = (k as f64 + 1.0 - pos) * s;
                if s <= 0.0 || rest <= left {
                    left -= rest.max(0.0);
                    pos = k as f64 + 1.0;
                } else {
                    pos += left / s;
                    left = 0.0;
                }
            }
            pos
        }
    }
}

/// The tool's tip at position `pos` (on move `floor(pos)`, or the last
/// move's end), its tool and program line; `None` without moves.
pub fn tip(moves: &[Move], pos: f64) -> Option<(DVec3, u32, usize)> {
    let last = moves.last()?;
    let k = pos.max(0.0).floor() as usize;
    match moves.get(k) {
        Some(m) => {
            let f = pos - k as f64;
            Some((m.from + (m.to - m.from) * f, m.tool, m.line))
        }
        None => Some((last.to, last.tool, last.line)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mv(from: [f64; 3], to: [f64; 3], kind: MoveKind, feed: f64, line: usize) -> Move {
        Move {
            from: DVec3::from_array(from),
            to: DVec3::from_array(to),
            kind,
            tool: 1,
            line,
            feed,
            operation: None,
        }
    }

    /// Moves per second advance by count; real time by each move's
    /// length over its feed (a 100 mm feed at 600 mm/min takes 10 s, a
    /// 500 mm rapid 3 s, a zero-length move nothing); never past the end.
    #[test]
    fn playback_advances_by_moves_or_by_the_feed_rates() {
        let moves = [
            mv([0.0; 3], [100.0, 0.0, 0.0], MoveKind::Feed, 600.0, 5),
            mv(
                [100.0, 0.0, 0.0],
                [100.0, 0.0, 0.0],
                MoveKind::Feed,
                600.0,
                6,
            ),
            mv(
                [100.0, 0.0, 0.0],
                [100.0, 500.0, 0.0],
                MoveKind::Rapid,
                0.0,
                7,
            ),
        ];
        assert_eq!(advance(&moves, 0.0, 0.5, Speed::Moves(2.0)), 1.0);
        assert_eq!(advance(&moves, 2.5, 10.0, Speed::Moves(2.0)), 3.0);
        assert_eq!(advance(&moves, 0.0, 5.0, Speed::RealTime), 0.5);
        // The rest of the feed (5 s), the zero-length move, half the rapid.
        let p = advance(&moves, 0.5, 6.5, Speed::RealTime);
        assert!((p - 2.5).abs() < 1e-12, "{p}");
        assert_eq!(advance(&moves, 0.0, 1e9, Speed::RealTime), 3.0);
        let (t, tool, line) = tip(&moves, 0.25).unwrap();
        assert_eq!((t, tool, line), (DVec3::new(25.0, 0.0, 0.0), 1, 5));
        assert_eq!(tip(&moves, 3.0).unwrap().0, DVec3::new(100.0, 500.0, 0.0));
        assert!(tip(&[], 0.0).is_none());
    }
}
