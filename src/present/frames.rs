//! The render thread: paces frames, acquires the next surface texture,
//! draws the current screen, waits for the GPU, presents, and timestamps
//! each presented frame on the run's [`Clock`]. It is told what to draw by
//! the window thread ([`super::window`]) and reports frames back through a
//! queue, so the window thread never blocks on the display.

use std::collections::VecDeque;
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

use winit::event_loop::EventLoopProxy;

use super::clock::{Clock, FramePacer};
use super::gpu::Gpu;
use super::renderer::Renderer;
use crate::experiment::trial::{Rect, Screen};

/// What the render thread tells the window thread.
#[derive(Debug)]
pub(super) enum UserEvent {
    /// Frames were added to the [`PresentedFrames`] queue.
    Presented,
    /// Drawing failed or the device was lost.
    RenderFailed(String),
    /// The participant fields were answered (or why not).
    Participant(Result<crate::experiment::participant::ParticipantInfo, String>),
}

/// Frames presented and not yet fed to the trial machine, in presentation
/// order, as `(generation, t_ns)`. A queue rather than one event per frame
/// so that, before feeding a click or key, the window thread can feed every
/// frame presented before it: a click is then never taken for one before
/// a stimulus onset that had in fact already happened.
pub(super) type PresentedFrames = Arc<Mutex<VecDeque<(u64, u64)>>>;

/// What the window thread tells the render thread.
#[derive(Debug)]
pub(super) enum Command {
    /// Draw `screen` from the next frame on; tag its frames `generation`.
    Show { generation: u64, screen: Screen },
    /// The window's size changed.
    Resize {
        width_px: u32,
        height_px: u32,
        stimulus_rect: Rect,
        dot_centre: (f64, f64),
    },
}

/// Starts the render thread on `target`. Returns the channel that tells it
/// what to draw (it ends when the channel is dropped), the queue it reports
/// presented frames into, and its handle.
pub(super) fn spawn(
    target: RenderTarget,
    clock: Clock,
    pacer: FramePacer,
    proxy: EventLoopProxy<UserEvent>,
) -> std::io::Result<(Sender<Command>, PresentedFrames, JoinHandle<()>)> {
    let (commands, receiver) = mpsc::channel();
    let presented = PresentedFrames::default();
    let queue = presented.clone();
    let thread = std::thread::Builder::new()
        .name("texsearch render".into())
        .spawn(move || {
            let _guard = PanicGuard(proxy.clone());
            if let Err(message) = render_loop(target, clock, pacer, &receiver, &queue, &proxy) {
                let _ = proxy.send_event(UserEvent::RenderFailed(message));
            }
        })?;
    Ok((commands, presented, thread))
}

/// Tells the window thread if the render thread dies of a panic (wgpu
/// panics on validation errors), so the session ends with an error instead
/// of waiting for frames that never come.
struct PanicGuard(EventLoopProxy<UserEvent>);

impl Drop for PanicGuard {
    fn drop(&mut self) {
        if std::thread::panicking() {
            let _ = self
                .0
                .send_event(UserEvent::RenderFailed("the render thread panicked".into()));
        }
    }
}

/// What the render thread owns.
pub(super) struct RenderTarget {
    pub(super) surface: wgpu::Surface<'static>,
    pub(super) config: wgpu::SurfaceConfiguration,
    pub(super) view_format: wgpu::TextureFormat,
    pub(super) gpu: Gpu,
    pub(super) renderer: Renderer,
}

/// The render thread: waits for the pacer (or a new screen, which is drawn
/// at once), acquires the next surface texture, draws the current screen,
/// waits for the GPU, presents and reports the presentation time. Returns
/// when the window thread hangs up.
fn render_loop(
    mut target: RenderTarget,
    clock: Clock,
    mut pacer: FramePacer,
    commands: &Receiver<Command>,
    presented: &PresentedFrames,
    proxy: &EventLoopProxy<UserEvent>,
) -> Result<(), String> {
    let mut current: Option<(u64, Screen)> = None;
    loop {
        let wake = pacer.next_wake(Instant::now());
        loop {
            let timeout = wake.saturating_duration_since(Instant::now());
            match commands.recv_timeout(timeout) {
                Ok(Command::Show { generation, screen }) => {
                    target.renderer.prepare(&screen);
                    current = Some((generation, screen));
                    // A new screen is drawn now, not at the next wake-up;
                    // pacing restarts from it.
                    pacer.restart();
                    break;
                }
                Ok(Command::Resize {
                    width_px,
                    height_px,
                    stimulus_rect,
                    dot_centre,
                }) => {
                    target.config.width = width_px.max(1);
                    target.config.height = height_px.max(1);
                    target.surface.configure(&target.gpu.device, &target.config);
                    target
                        .renderer
                        .layout(width_px, height_px, stimulus_rect, dot_centre);
                    if let Some((_, screen)) = &current {
                        target.renderer.prepare(screen);
                    }
                }
                Err(RecvTimeoutError::Timeout) => break,
                Err(RecvTimeoutError::Disconnected) => return Ok(()),
            }
        }
        let Some((generation, screen)) = &current else {
            continue;
        };
        let frame = match target.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(frame)
            | wgpu::CurrentSurfaceTexture::Suboptimal(frame) => frame,
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => {
                continue
            }
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                target.surface.configure(&target.gpu.device, &target.config);
                continue;
            }
            wgpu::CurrentSurfaceTexture::Validation => {
                return Err("the surface texture could not be acquired (validation error)".into())
            }
        };
        let view = frame.texture.create_view(&wgpu::TextureViewDescriptor {
            format: Some(target.view_format),
            ..Default::default()
        });
        let mut encoder = target
            .gpu
            .device
            .create_command_encoder(&Default::default());
        target
            .renderer
            .draw(&mut encoder, &view, screen)
            .map_err(|e| e.to_string())?;
        let submission = target.gpu.queue.submit([encoder.finish()]);
        target
            .gpu
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(submission),
                timeout: None,
            })
            .map_err(|e| format!("waiting for the GPU: {e}"))?;
        target.gpu.queue.present(frame);
        let t_ns = clock.now_ns();
        presented
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push_back((*generation, t_ns));
        if proxy.send_event(UserEvent::Presented).is_err() {
            return Ok(());
        }
    }
}
