//! WsSocket: an upgraded WebSocket read and written as a socket by the same connection code
//! as TCP, and moved whole to its match's shard as a TLS stream is (its TCP socket taken off
//! one runtime and put on the other inside it), so its framing and encryption run beside its
//! match.
//!
//! Reading yields the bytes of the client's binary messages, which may cut the stream
//! anywhere. A text message, one beyond the message limit or a broken frame ends the reading
//! side (the connection sees the stream end) and names the close code (1003, 1009, 1002)
//! the WebSocket is closed with at shutdown; otherwise it closes normally (1000). Writing
//! sends whatever whole protocol messages have been written as one binary message at each
//! flush; a message's part stays buffered until its message is whole.

use crate::Movable;
use crate::listener::Socket;
use bytes::BytesMut;
use futures_util::{Sink, Stream};
use std::pin::Pin;
use std::task::{Context, Poll, ready};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio_tungstenite::WebSocketStream;
use tokio_tungstenite::tungstenite::protocol::CloseFrame;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::{Error as WsError, Message};

/// Bytes written and not yet sent that make a write wait: about a socket's buffer.
const WRITE_BEHIND: usize = 64 * 1024;

/// One upgraded WebSocket on a socket `S` (TCP, or TLS over TCP).
pub struct WsSocket<S: Socket> {
    ws: WebSocketStream<Movable<S>>,
    /// What the last binary message brought that has not been read.
    read: BytesMut,
    /// Written, not yet sent (whole messages, then perhaps part of one).
    write: BytesMut,
    /// Set when the client broke the protocol or closed: the code to close with.
    ended: Option<CloseCode>,
    /// The closing frame has been queued.
    closing: bool,
}

impl<S: Socket> WsSocket<S> {
    pub(crate) fn new(ws: WebSocketStream<Movable<S>>) -> Self {
        Self {
            ws,
            read: BytesMut::new(),
            write: BytesMut::new(),
            ended: None,
            closing: false,
        }
    }

    /// Queues the closing frame (once).
    fn queue_close(&mut self, code: CloseCode) -> std::io::Result<()> {
        if self.closing {
            return Ok(());
        }
        self.closing = true;
        let reason = "".into();
        let close = Message::Close(Some(CloseFrame { code, reason }));
        Pin::new(&mut self.ws).start_send(close).map_err(io)
    }

    /// Sends what whole messages are written, as one binary message.
    fn poll_send_whole(&mut self, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        let whole = springlock_net::whole_messages(&self.write);
        if whole > 0 {
            ready!(Pin::new(&mut self.ws).poll_ready(cx)).map_err(io)?;
            let message = Message::Binary(self.write.split_to(whole).freeze());
            Pin::new(&mut self.ws).start_send(message).map_err(io)?;
        }
        Pin::new(&mut self.ws).poll_flush(cx).map_err(io)
    }
}

fn io(e: WsError) -> std::io::Error {
    match e {
        WsError::Io(e) => e,
        e => std::io::Error::other(e),
    }
}

impl<S: Socket> AsyncRead for WsSocket<S> {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let this = self.get_mut();
        while this.read.is_empty() && this.ended.is_none() {
            let code = match ready!(Pin::new(&mut this.ws).poll_next(cx)) {
                Some(Ok(Message::Binary(bytes))) => {
                    this.read.extend_from_slice(&bytes);
                    continue;
                }
                Some(Ok(Message::Text(_))) => CloseCode::Unsupported,
                Some(Ok(Message::Close(_))) | None => CloseCode::Normal,
                Some(Ok(_)) => continue,
                Some(Err(WsError::Capacity(_))) => CloseCode::Size,
                Some(Err(_)) => CloseCode::Protocol,
            };
            this.ended = Some(code);
            // A client that broke the protocol is told why at once: its connection may be
            // dropped before it is shut down (during its hello).
            if code != CloseCode::Normal && this.queue_close(code).is_ok() {
                let _ = Pin::new(&mut this.ws).poll_flush(cx);
            }
        }
        let n = this.read.len().min(buf.remaining());
        buf.put_slice(&this.read.split_to(n));
        Poll::Ready(Ok(()))
    }
}

impl<S: Socket> AsyncWrite for WsSocket<S> {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let this = self.get_mut();
        // A message's part is always taken, so that its message can become whole.
        if this.write.len() >= WRITE_BEHIND && springlock_net::whole_messages(&this.write) > 0 {
            ready!(this.poll_send_whole(cx))?;
        }
        this.write.extend_from_slice(buf);
        Poll::Ready(Ok(buf.len()))
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        self.get_mut().poll_send_whole(cx)
    }

    /// Sends what is written, then the close, with the code the client earned.
    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        let this = self.get_mut();
        ready!(this.poll_send_whole(cx))?;
        if !this.closing {
            ready!(Pin::new(&mut this.ws).poll_ready(cx)).map_err(io)?;
            this.queue_close(this.ended.unwrap_or(CloseCode::Normal))?;
        }
        match ready!(Pin::new(&mut this.ws).poll_flush(cx)) {
            // The client may have closed first.
            Ok(()) | Err(WsError::ConnectionClosed) => Poll::Ready(Ok(())),
            Err(e) => Poll::Ready(Err(io(e))),
        }
    }
}

/// The WebSocket moves whole: its socket is taken off one runtime and put on the other
/// inside it.
impl<S: Socket> Socket for WsSocket<S> {
    type Moving = Self;

    fn detach(mut self) -> std::io::Result<Self> {
        self.ws.get_mut().detach()?;
        Ok(self)
    }

    fn attach(mut moving: Self) -> std::io::Result<Self> {
        moving.ws.get_mut().attach()?;
        Ok(moving)
    }
}
