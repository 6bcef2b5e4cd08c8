//! The codec of gaitq's own service: prost messages, decoded from one
//! contiguous slice.
//!
//! tonic's stock prost codec decodes through its `DecodeBuf`, so every
//! field read is a bounds-checked call through the buffer's cursor, some
//! hundred of them for a frame of seven quaternions. A message is always
//! whole in one buffer by the time it is decoded, so this decodes the same
//! bytes from a `&[u8]`, and encodes as the stock codec does.

use prost::Message;
use prost::bytes::Buf;
use std::marker::PhantomData;
use tonic::Status;
use tonic::codec::{Codec, DecodeBuf, Decoder};
use tonic_prost::ProstEncoder;

/// Named by `build.rs` for the generated client and server.
#[derive(Debug, Clone)]
pub struct SliceCodec<T, U>(PhantomData<(T, U)>);

impl<T, U> Default for SliceCodec<T, U> {
    fn default() -> Self {
        SliceCodec(PhantomData)
    }
}

impl<T, U> Codec for SliceCodec<T, U>
where
    T: Message + Send + 'static,
    U: Message + Default + Send + 'static,
{
    type Encode = T;
    type Decode = U;
    type Encoder = ProstEncoder<T>;
    type Decoder = SliceDecoder<U>;

    fn encoder(&mut self) -> Self::Encoder {
        ProstEncoder::default()
    }

    fn decoder(&mut self) -> Self::Decoder {
        SliceDecoder(PhantomData)
    }
}

/// Decodes a `U` from the message's bytes as one slice.
#[derive(Debug, Clone)]
pub struct SliceDecoder<U>(PhantomData<U>);

impl<U: Message + Default> Decoder for SliceDecoder<U> {
    type Item = U;
    type Error = Status;

    fn decode(&mut self, buf: &mut DecodeBuf<'_>) -> Result<Option<U>, Status> {
        let len = buf.remaining();
        let decoded = if buf.chunk().len() == len {
            let item = U::decode(buf.chunk());
            buf.advance(len);
            item
        } else {
            // Not contiguous after all: gather it once.
            U::decode(buf.copy_to_bytes(len))
        };
        // As tonic's own codec does: a message that does not parse is
        // INTERNAL (https://github.com/grpc/grpc/blob/master/doc/statuscodes.md).
        decoded
            .map(Some)
            .map_err(|e| Status::internal(e.to_string()))
    }
}
