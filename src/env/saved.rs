//! An env's whole state as a checked blob, for an exact `--resume`
//! ([`super::Env::save_state`] / [`super::Env::load_state`]).
//!
//! Layout (little-endian): the magic `QSDSTATE`, this format's version
//! (u16), the owner's id (an env id, or `qsd/experience` for an agent's
//! envs), the owner's own state version (u32) and the qsd version that
//! wrote it, then the owner's fields, then a CRC-32 of everything before.
//! Reading checks all of it before the owner sees a field, and the owner
//! reads every field into locals before it changes anything, so a state
//! from another env, env version or qsd build, or a torn one, is refused
//! whole and never half-used.
//!
//! Why not serde: no binary serde format is in the dependency tree, and
//! JSON text does not carry an f64 (or a u128 RNG position) exactly without
//! care; the fields here are few and fixed per owner.

use super::{EnvError, EnvRng};

const MAGIC: &[u8; 8] = b"QSDSTATE";
const FORMAT: u16 = 1;
/// The qsd build a state came from: a state is only read by the same one
/// (an env's dynamics or an encoder's layout may differ between versions).
const BUILD: &str = env!("CARGO_PKG_VERSION");

/// Writes a state blob: [`StateWriter::new`], the fields, [`StateWriter::finish`].
pub struct StateWriter {
    buf: Vec<u8>,
}

impl StateWriter {
    /// A blob for `owner`'s state, `version` of its layout.
    pub fn new(owner: &str, version: u32) -> StateWriter {
        let mut w = StateWriter {
            buf: Vec::with_capacity(64),
        };
        w.buf.extend_from_slice(MAGIC);
        w.buf.extend_from_slice(&FORMAT.to_le_bytes());
        w.str(owner);
        w.u64(u64::from(version));
        w.str(BUILD);
        w
    }

    pub fn u64(&mut self, x: u64) -> &mut Self {
        self.buf.extend_from_slice(&x.to_le_bytes());
        self
    }

    pub fn usize(&mut self, x: usize) -> &mut Self {
        self.u64(x as u64)
    }

    /// Exactly (its bits).
    pub fn f64(&mut self, x: f64) -> &mut Self {
        self.u64(x.to_bits())
    }

    pub fn bool(&mut self, x: bool) -> &mut Self {
        self.buf.push(u8::from(x));
        self
    }

    pub fn f64s(&mut self, xs: &[f64]) -> &mut Self {
        self.usize(xs.len());
        for &x in xs {
            self.f64(x);
        }
        self
    }

    pub fn bytes(&mut self, xs: &[u8]) -> &mut Self {
        self.usize(xs.len());
        self.buf.extend_from_slice(xs);
        self
    }

    pub fn str(&mut self, s: &str) -> &mut Self {
        self.bytes(s.as_bytes())
    }

    /// The RNG's seed, stream and position (ChaCha8's 49-byte state).
    pub fn rng(&mut self, rng: &EnvRng) -> &mut Self {
        self.bytes(&rng.0.serialize_state())
    }

    /// The two settings most envs are saved under (their options): the
    /// episode step limit and the reset noise; read by [`StateReader::settings`].
    pub fn settings(&mut self, max_steps: usize, noise: f64) -> &mut Self {
        self.usize(max_steps).f64(noise)
    }

    /// The blob, with its CRC-32.
    pub fn finish(mut self) -> Vec<u8> {
        let crc = crc32fast::hash(&self.buf);
        self.buf.extend_from_slice(&crc.to_le_bytes());
        self.buf
    }
}

/// Reads a blob written by [`StateWriter`], field by field in the same order.
pub struct StateReader<'a> {
    data: &'a [u8],
    pos: usize,
    owner: String,
}

impl<'a> StateReader<'a> {
    /// Checks `blob` whole (CRC, magic, format, owner, version, build)
    /// before any field is read.
    pub fn open(blob: &'a [u8], owner: &str, version: u32) -> Result<StateReader<'a>, EnvError> {
        let err = |m: String| state_error(owner, m);
        let Some((body, crc)) = blob.split_last_chunk::<4>() else {
            return Err(err(format!("{} bytes are too few", blob.len())));
        };
        if crc32fast::hash(body) != u32::from_le_bytes(*crc) {
            return Err(err("damaged (its checksum does not match)".into()));
        }
        if !body.starts_with(MAGIC) {
            return Err(err("not a qsd saved state".into()));
        }
        let mut r = StateReader {
            data: body,
            pos: MAGIC.len(),
            owner: owner.to_string(),
        };
        let format = u16::from_le_bytes(r.take(2)?.try_into().map_err(|_| r.torn())?);
        if format != FORMAT {
            return Err(err(format!(
                "format {format}, this qsd reads format {FORMAT}"
            )));
        }
        let (who, v, build) = (r.string()?, r.u64()?, r.string()?);
        if who != owner {
            return Err(err(format!("it is `{who}`'s")));
        }
        if build != BUILD {
            return Err(err(format!(
                "written by qsd {build}, this is qsd {BUILD}; resume with that qsd"
            )));
        }
        if v != u64::from(version) {
            return Err(err(format!("version {v}, this qsd's is {version}")));
        }
        Ok(r)
    }

    fn torn(&self) -> EnvError {
        state_error(
            &self.owner,
            format!("ends early, at byte {} (torn?)", self.pos),
        )
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], EnvError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.data.len());
        let Some(end) = end else {
            return Err(self.torn());
        };
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    pub fn u64(&mut self) -> Result<u64, EnvError> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes(b.try_into().map_err(|_| self.torn())?))
    }

    pub fn usize(&mut self) -> Result<usize, EnvError> {
        let x = self.u64()?;
        usize::try_from(x).map_err(|_| self.invalid(format!("count {x}")))
    }

    pub fn f64(&mut self) -> Result<f64, EnvError> {
        Ok(f64::from_bits(self.u64()?))
    }

    pub fn bool(&mut self) -> Result<bool, EnvError> {
        match self.take(1)?[0] {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(self.invalid(format!("flag byte {b}"))),
        }
    }

    /// A length, checked against the bytes left before anything is allocated.
    fn len(&mut self, each: usize) -> Result<usize, EnvError> {
        let n = self.usize()?;
        match n.checked_mul(each) {
            Some(b) if b <= self.data.len() - self.pos => Ok(n),
            _ => Err(self.torn()),
        }
    }

    pub fn f64s(&mut self) -> Result<Vec<f64>, EnvError> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }

    pub fn bytes(&mut self) -> Result<&'a [u8], EnvError> {
        let n = self.len(1)?;
        self.take(n)
    }

    pub fn string(&mut self) -> Result<String, EnvError> {
        let b = self.bytes()?;
        String::from_utf8(b.to_vec()).map_err(|_| self.invalid("a name that is not UTF-8".into()))
    }

    pub fn rng(&mut self) -> Result<EnvRng, EnvError> {
        let b = self.bytes()?;
        let s: &[u8; 49] = b
            .try_into()
            .map_err(|_| self.invalid(format!("an RNG state of {} bytes", b.len())))?;
        Ok(EnvRng(rand::rngs::ChaCha8Rng::deserialize_state(s)))
    }

    /// A field's value that this owner cannot hold (`what` names it).
    pub fn invalid(&self, what: String) -> EnvError {
        state_error(&self.owner, format!("holds {what}"))
    }

    /// Requires `got == want` for a setting the state was saved under.
    pub fn expect<T: PartialEq + std::fmt::Debug>(
        &self,
        what: &str,
        got: T,
        want: T,
    ) -> Result<(), EnvError> {
        match got == want {
            true => Ok(()),
            false => Err(state_error(
                &self.owner,
                format!("has {what} {got:?}, this run {want:?} (another config?)"),
            )),
        }
    }

    /// Reads a count that must be `want` (a setting the state was saved under).
    pub fn expect_usize(&mut self, what: &str, want: usize) -> Result<(), EnvError> {
        let got = self.usize()?;
        self.expect(what, got, want)
    }

    /// Reads a number that must be `want`, bit for bit.
    pub fn expect_f64(&mut self, what: &str, want: f64) -> Result<(), EnvError> {
        let got = self.f64()?;
        match got.to_bits() == want.to_bits() {
            true => Ok(()),
            false => self.expect(what, got, want),
        }
    }

    /// Requires the settings [`StateWriter::settings`] wrote to be these.
    pub fn settings(&mut self, max_steps: usize, noise: f64) -> Result<(), EnvError> {
        self.expect_usize("max_episode_steps", max_steps)?;
        self.expect_f64("reset_noise", noise)
    }

    /// `N` numbers written by [`StateWriter::f64s`] (`what` names them).
    pub fn f64_array<const N: usize>(&mut self, what: &str) -> Result<[f64; N], EnvError> {
        let v = self.f64s()?;
        v.try_into()
            .map_err(|v: Vec<f64>| self.invalid(format!("{} {what}, not {N}", v.len())))
    }

    /// Every field was read: nothing may be left over.
    pub fn finish(self) -> Result<(), EnvError> {
        match self.pos == self.data.len() {
            true => Ok(()),
            false => Err(state_error(
                &self.owner,
                format!("{} bytes more than its fields", self.data.len() - self.pos),
            )),
        }
    }
}

pub(crate) fn state_error(id: &str, message: String) -> EnvError {
    EnvError::State {
        id: id.into(),
        message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob() -> Vec<u8> {
        let mut w = StateWriter::new("testbed/x", 3);
        let mut rng = EnvRng::new(9);
        rng.unit();
        w.u64(7)
            .f64(-0.1)
            .bool(true)
            .f64s(&[1.5, f64::MIN_POSITIVE]);
        w.rng(&rng);
        w.finish()
    }

    #[test]
    fn fields_come_back_exactly_and_the_rng_continues() {
        let b = blob();
        let mut r = StateReader::open(&b, "testbed/x", 3).unwrap();
        assert_eq!(r.u64().unwrap(), 7);
        assert_eq!(r.f64().unwrap().to_bits(), (-0.1f64).to_bits());
        assert!(r.bool().unwrap());
        assert_eq!(r.f64s().unwrap(), [1.5, f64::MIN_POSITIVE]);
        let mut back = r.rng().unwrap();
        r.finish().unwrap();
        let mut rng = EnvRng::new(9);
        rng.unit();
        assert_eq!(back.unit(), rng.unit());
    }

    #[test]
    fn another_owner_version_or_a_damaged_blob_is_refused() {
        let b = blob();
        let msg = |r: Result<StateReader, EnvError>| r.err().unwrap().to_string();
        assert!(msg(StateReader::open(&b, "testbed/y", 3)).contains("`testbed/x`'s"));
        assert!(msg(StateReader::open(&b, "testbed/x", 4)).contains("version 3"));
        let mut bad = b.clone();
        bad[20] ^= 1;
        assert!(msg(StateReader::open(&bad, "testbed/x", 3)).contains("damaged"));
        assert!(msg(StateReader::open(&b[..3], "testbed/x", 3)).contains("too few"));
        // Reading past the fields, or leaving some unread, is an error.
        let mut r = StateReader::open(&b, "testbed/x", 3).unwrap();
        r.u64().unwrap();
        assert!(r.finish().unwrap_err().to_string().contains("bytes more"));
    }
}
