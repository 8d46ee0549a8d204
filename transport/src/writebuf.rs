use std::mem::MaybeUninit;

use bytes::buf::UninitSlice;

/// A fixed-size output buffer in transport memory that implements
/// [`bytes::BufMut`], so `prost::Message::encode` can write a message straight
/// into a loaned shared-memory sample.
pub struct WriteBuf<'a> {
    mem: &'a mut [MaybeUninit<u8>],
    written: usize,
}

impl<'a> WriteBuf<'a> {
    pub fn from_uninit(mem: &'a mut [MaybeUninit<u8>]) -> Self {
        Self { mem, written: 0 }
    }

    pub fn from_init(mem: &'a mut [u8]) -> Self {
        // SAFETY: `u8` and `MaybeUninit<u8>` have the same layout, and this buffer
        // only ever writes initialised bytes through the view.
        let mem = unsafe { &mut *(mem as *mut [u8] as *mut [MaybeUninit<u8>]) };
        Self { mem, written: 0 }
    }

    /// Bytes written so far.
    pub fn written(&self) -> usize {
        self.written
    }

    pub fn capacity(&self) -> usize {
        self.mem.len()
    }

    /// Copies `src` in.
    pub fn write(&mut self, src: &[u8]) {
        bytes::BufMut::put_slice(self, src);
    }
}

// SAFETY: `chunk_mut` returns exactly the unwritten tail, and `advance_mut` only
// moves the cursor over bytes the caller has written (the `BufMut` contract).
unsafe impl bytes::BufMut for WriteBuf<'_> {
    fn remaining_mut(&self) -> usize {
        self.mem.len() - self.written
    }

    unsafe fn advance_mut(&mut self, cnt: usize) {
        assert!(
            cnt <= self.remaining_mut(),
            "advance past the end of a WriteBuf"
        );
        self.written += cnt;
    }

    fn chunk_mut(&mut self) -> &mut UninitSlice {
        UninitSlice::uninit(&mut self.mem[self.written..])
    }
}
