//! The codec of gaitq's own service: prost messages, decoded from one
//! contiguous slice, and a live stream's frames and angles by hand.
//!
//! tonic's stock prost codec decodes through its `DecodeBuf`, so every
//! field read is a bounds-checked call through the buffer's cursor, some
//! hundred of them for a frame of seven quaternions. A message is always
//! whole in one buffer by the time it is decoded, so this decodes the same
//! bytes from a `&[u8]`. The two messages a stream carries sixty times a
//! second go through [`super::wire`], which writes and reads the same
//! bytes as prost; the codec picks them out by type, a test the compiler
//! settles for each message type.

use super::wire;
use crate::grpc::pb;
use prost::Message;
use prost::bytes::Buf;
use std::any::Any;
use std::marker::PhantomData;
use tonic::Status;
use tonic::codec::{BufferSettings, Codec, DecodeBuf, Decoder, EncodeBuf, Encoder};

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
    type Encoder = StreamEncoder<T>;
    type Decoder = SliceDecoder<U>;

    fn encoder(&mut self) -> Self::Encoder {
        StreamEncoder(PhantomData)
    }

    fn decoder(&mut self) -> Self::Decoder {
        SliceDecoder(PhantomData)
    }
}

/// Each stream's encode and decode buffer starts at this size, and grows
/// for larger messages. tonic's default of 8 KiB makes each message of a
/// live stream (about 200 bytes) land in fresh cache lines until the
/// buffer wraps: 16 MiB walked through at 2,000 streams. A buffer of a
/// few messages is reused from its start while it stays in the cache.
const STREAM_BUFFER_BYTES: usize = 1024;

/// tonic's default: an encoded batch of messages is sent at 32 KiB.
const YIELD_THRESHOLD_BYTES: usize = 32 * 1024;

fn buffer_settings() -> BufferSettings {
    BufferSettings::new(STREAM_BUFFER_BYTES, YIELD_THRESHOLD_BYTES)
}

/// Encodes a `T` as tonic's prost encoder does, a stream's frames and
/// angles by hand.
#[derive(Debug, Clone)]
pub struct StreamEncoder<T>(PhantomData<T>);

impl<T: Message + 'static> Encoder for StreamEncoder<T> {
    type Item = T;
    type Error = Status;

    fn encode(&mut self, item: T, buf: &mut EncodeBuf<'_>) -> Result<(), Status> {
        let item_any = &item as &dyn Any;
        if let Some(r) = item_any.downcast_ref::<pb::JointAnglesResponse>()
            && wire::encode_response(r, buf)
        {
            return Ok(());
        }
        if let Some(r) = item_any.downcast_ref::<pb::JointAnglesRequest>()
            && wire::encode_request(r, buf)
        {
            return Ok(());
        }
        // As tonic's prost encoder: the buffer grows, so encoding cannot fail.
        item.encode(buf)
            .expect("Message only errors if not enough space");
        Ok(())
    }

    fn buffer_settings(&self) -> BufferSettings {
        buffer_settings()
    }
}

/// Decodes a `U` from the message's bytes as one slice.
#[derive(Debug, Clone)]
pub struct SliceDecoder<U>(PhantomData<U>);

impl<U: Message + Default + 'static> Decoder for SliceDecoder<U> {
    type Item = U;
    type Error = Status;

    fn decode(&mut self, buf: &mut DecodeBuf<'_>) -> Result<Option<U>, Status> {
        let len = buf.remaining();
        let decoded = if buf.chunk().len() == len {
            let mut fast: Option<U> = None;
            let slot = &mut fast as &mut dyn Any;
            if let Some(slot) = slot.downcast_mut::<Option<pb::JointAnglesRequest>>() {
                *slot = wire::decode_request(buf.chunk());
            } else if let Some(slot) = slot.downcast_mut::<Option<pb::JointAnglesResponse>>() {
                *slot = wire::decode_response(buf.chunk());
            }
            let item = match fast {
                Some(item) => Ok(item),
                None => U::decode(buf.chunk()),
            };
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

    fn buffer_settings(&self) -> BufferSettings {
        buffer_settings()
    }
}
