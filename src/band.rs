//! Bands: an image split into N horizontal pieces for N processes (a Slurm job
//! array), and the metadata each piece carries so that `merge` can prove the pieces
//! belong together.
//!
//! A band is a run of whole strips, so it is rendered exactly as the same rows of
//! the full render are (a band is a crop window, and crops are exact; see
//! `render`), and the strips a band's process renders start on the full render's
//! strip boundaries.

use crate::error::{Error, Result};
use crate::film::Rect;
use crate::fingerprint::Fingerprint;

/// Band `index` of `count` (0 ≤ index < count), as Slurm's array index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Band {
    pub index: u32,
    pub count: u32,
}

impl Band {
    /// Parses `K/N`.
    pub fn parse(s: &str) -> Result<Band> {
        let bad = || {
            Error::Usage(format!(
                "--band wants K/N with 0 <= K < N (band K of N), got \"{s}\""
            ))
        };
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u32 = k.trim().parse().map_err(|_| bad())?;
        let count: u32 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 {
            return Err(Error::Usage(format!(
                "--band {s}: the number of bands N must be at least 1"
            )));
        }
        if index >= count {
            return Err(Error::Usage(format!(
                "--band {s}: band index K must be below N = {count} (bands are numbered 0 to {})",
                count - 1
            )));
        }
        Ok(Band { index, count })
    }

    /// The pixel rows of this band of `window` (the whole render: the full image or
    /// the crop window) when strips are `strip_height` rows: strips are shared out
    /// as evenly as whole strips allow.
    pub fn rect(&self, window: Rect, strip_height: u32) -> Result<Rect> {
        let sh = i64::from(strip_height.max(1));
        let strips = (window.height() as i64 + sh - 1) / sh;
        if i64::from(self.count) > strips {
            return Err(Error::Usage(format!(
                "--band {}/{}: the image has only {strips} strips of {sh} rows; \
                 use at most {strips} bands (or a smaller --strip-height)",
                self.index, self.count
            )));
        }
        let (k, n) = (i64::from(self.index), i64::from(self.count));
        let (s0, s1) = (k * strips / n, (k + 1) * strips / n);
        Ok(Rect {
            x0: window.x0,
            x1: window.x1,
            y0: window.y0 + s0 * sh,
            y1: (window.y0 + s1 * sh).min(window.y1),
        })
    }
}

/// What a band part says about itself (stored in the part file).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PartInfo {
    /// The fingerprint of the scene and settings the part was rendered from.
    pub fingerprint: Fingerprint,
    pub band: Band,
    /// Size of the full image.
    pub image: (u32, u32),
    /// The window all bands together cover (the full image or the crop window).
    pub window: Rect,
    /// The rows of `window` this part holds, `[y0, y1)` in image coordinates.
    pub rows: (u32, u32),
    /// Rows per strip of the render (bands are whole strips).
    pub strip_height: u32,
}

/// Name of the EXR header attribute that holds [`PartInfo::to_text`].
pub const PART_ATTRIBUTE: &str = "scanrenderPart";

impl PartInfo {
    /// One line of text, `key=value` pairs.
    pub fn to_text(&self) -> String {
        let w = self.window;
        format!(
            "scanrender-part v1 fingerprint={} band={}/{} image={}x{} window={},{},{},{} rows={},{} strip={}",
            self.fingerprint.to_hex(),
            self.band.index,
            self.band.count,
            self.image.0,
            self.image.1,
            w.x0,
            w.x1,
            w.y0,
            w.y1,
            self.rows.0,
            self.rows.1,
            self.strip_height
        )
    }

    /// Parses [`to_text`](Self::to_text); `None` if anything is missing or malformed.
    pub fn from_text(s: &str) -> Option<PartInfo> {
        let mut words = s.split_whitespace();
        if words.next()? != "scanrender-part" || words.next()? != "v1" {
            return None;
        }
        let (mut fp, mut band, mut image, mut window, mut rows, mut strip) =
            (None, None, None, None, None, None);
        let nums = |v: &str, sep: char| -> Option<Vec<i64>> {
            v.split(sep).map(|t| t.parse::<i64>().ok()).collect()
        };
        let pair = |v: &str, sep: char| -> Option<(u32, u32)> {
            match nums(v, sep)?.as_slice() {
                &[a, b] => Some((u32::try_from(a).ok()?, u32::try_from(b).ok()?)),
                _ => None,
            }
        };
        for w in words {
            let (k, v) = w.split_once('=')?;
            match k {
                "fingerprint" => fp = Fingerprint::from_hex(v),
                "band" => {
                    band = pair(v, '/').map(|(index, count)| Band { index, count });
                }
                "image" => image = pair(v, 'x'),
                "window" => {
                    window = match nums(v, ',')?.as_slice() {
                        &[x0, x1, y0, y1] => Some(Rect::new(x0, y0, x1, y1)),
                        _ => None,
                    };
                }
                "rows" => rows = pair(v, ','),
                "strip" => strip = v.parse().ok(),
                _ => return None,
            }
        }
        Some(PartInfo {
            fingerprint: fp?,
            band: band?,
            image: image?,
            window: window?,
            rows: rows?,
            strip_height: strip?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bands_tile_the_window_in_whole_strips() {
        let window = Rect::new(3, 5, 40, 105); // 100 rows, strips of 16: 7 strips
        for n in 1..=7 {
            let mut next = window.y0;
            for k in 0..n {
                let r = Band { index: k, count: n }.rect(window, 16).unwrap();
                assert_eq!(r.y0, next, "{k}/{n}");
                assert_eq!((r.x0, r.x1), (3, 40));
                assert!(r.y1 > r.y0);
                assert!((r.y0 - window.y0) % 16 == 0);
                next = r.y1;
            }
            assert_eq!(next, window.y1);
        }
        assert!(Band { index: 0, count: 8 }.rect(window, 16).is_err());
    }

    #[test]
    fn parse_rejects_bad_bands() {
        assert_eq!(Band::parse("2/7").unwrap(), Band { index: 2, count: 7 });
        for bad in ["7/7", "0/0", "1", "a/3", "-1/3", "1/2/3"] {
            assert!(Band::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn part_info_round_trips() {
        let p = PartInfo {
            fingerprint: Fingerprint([7; 32]),
            band: Band {
                index: 3,
                count: 16,
            },
            image: (8192, 4096),
            window: Rect::new(0, 0, 8192, 4096),
            rows: (768, 1024),
            strip_height: 16,
        };
        assert_eq!(PartInfo::from_text(&p.to_text()), Some(p.clone()));
        assert_eq!(PartInfo::from_text("scanrender-part v2"), None);
        assert_eq!(
            PartInfo::from_text(&p.to_text().replace("strip=16", "")),
            None
        );
    }
}
