//! Wraps `mjVFS`, MuJoCo 2.2.2's in-memory file system: the only way to load a model from bytes.

use super::{init, sys, MjError, Result};
use std::ffi::CString;

/// An in-memory file system holding model files (`mjVFS`, 2,024,008 bytes, kept on the heap).
///
/// Put every file a model refers to (`<include>`, meshes) in the same VFS.
pub struct Vfs {
    raw: Box<sys::mjVFS>,
}

impl Vfs {
    /// An empty VFS (`mj_defaultVFS`).
    pub fn new() -> Result<Self> {
        init()?;
        // SAFETY: mjVFS is plain data (ints, chars, null pointers): all-zero bytes are a valid
        // value; building it on the heap keeps its 2 MB off the stack.
        let mut raw: Box<sys::mjVFS> = unsafe { Box::<sys::mjVFS>::new_zeroed().assume_init() };
        // SAFETY: raw points to a valid, exclusively owned mjVFS.
        unsafe { sys::mj_defaultVFS(raw.as_mut()) };
        Ok(Self { raw })
    }

    /// Adds a file `name` with the given bytes (`mj_makeEmptyFileVFS` and a copy).
    pub fn add(&mut self, name: &str, bytes: &[u8]) -> Result<()> {
        let cname = CString::new(name)
            .map_err(|_| MjError::Vfs(format!("file name {name:?} contains a NUL byte")))?;
        // 2.2.2 stores the name without its folder and raises an engine error (outside any
        // trap: the process would end) when that is empty or too long
        let base = name.rsplit(['/', '\\']).next().unwrap_or(name);
        if base.is_empty() {
            return Err(MjError::Vfs(format!(
                "file name {name:?} names a folder, not a file"
            )));
        }
        if name.len() >= sys::mjMAXVFSNAME as usize {
            return Err(MjError::Vfs(format!("file name {name:?} is too long")));
        }
        let size = i32::try_from(bytes.len())
            .map_err(|_| MjError::Vfs(format!("file {name:?} is too large")))?;
        // SAFETY: raw is a valid mjVFS and cname a NUL-terminated string.
        let rc = unsafe { sys::mj_makeEmptyFileVFS(self.raw.as_mut(), cname.as_ptr(), size) };
        match rc {
            0 => {}
            1 => return Err(MjError::Vfs(format!("full: cannot add {name:?}"))),
            2 => return Err(MjError::Vfs(format!("{name:?} is already present"))),
            _ => return Err(MjError::Vfs(format!("cannot add {name:?} (code {rc})"))),
        }
        let i = (self.raw.nfile - 1) as usize;
        if !bytes.is_empty() {
            // SAFETY: mj_makeEmptyFileVFS allocated filedata[i] with `size` bytes.
            unsafe {
                std::ptr::copy_nonoverlapping(
                    bytes.as_ptr(),
                    self.raw.filedata[i] as *mut u8,
                    bytes.len(),
                )
            };
        }
        Ok(())
    }

    /// Number of files held.
    pub fn len(&self) -> usize {
        self.raw.nfile as usize
    }

    /// Whether the VFS holds no file.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The bytes of the file MuJoCo finds for `name` (`mj_findFileVFS`): 2.2.2 stores and looks
    /// up names without their folder and in lower case, so `meshes/Foot.STL` finds `foot.stl`.
    /// `None` when no file matches (MuJoCo then reads the name from disk).
    pub fn find(&self, name: &str) -> Option<&[u8]> {
        let base = name.rsplit(['/', '\\']).next().unwrap_or(name);
        let key = base.to_ascii_lowercase();
        if key.is_empty() {
            return None;
        }
        for i in 0..self.len() {
            let stored = &self.raw.filename[i];
            let len = stored.iter().position(|&c| c == 0).unwrap_or(stored.len());
            let matches = len == key.len()
                && stored[..len]
                    .iter()
                    .zip(key.bytes())
                    .all(|(&c, k)| c as u8 == k);
            if matches {
                let size = usize::try_from(self.raw.filesize[i]).unwrap_or(0);
                // SAFETY: filedata[i] was allocated by mj_makeEmptyFileVFS with filesize[i]
                // bytes and lives until Drop; `slice` gives an empty slice for a null pointer.
                return Some(unsafe { super::slice(self.raw.filedata[i] as *const u8, size) });
            }
        }
        None
    }

    pub(crate) fn as_ptr(&self) -> *const sys::mjVFS {
        self.raw.as_ref()
    }
}

impl Drop for Vfs {
    fn drop(&mut self) {
        // SAFETY: frees the buffers allocated by mj_makeEmptyFileVFS; raw stays valid memory.
        unsafe { sys::mj_deleteVFS(self.raw.as_mut()) };
    }
}
