"""Streaming MP4 writer: H.264/yuv420p through imageio-ffmpeg's bundled ffmpeg, OpenCV mp4v fallback.

Frames go to the encoder as they are made; nothing holds the clip in memory. `close()` finalises the
file so that it plays even after an interruption (use it as a context manager).
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from ..errors import BadInput


class VideoWriter:
    def __init__(self, path, fps: int, size: tuple[int, int]):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fps = int(fps)
        self.width, self.height = size
        # yuv420p needs even dimensions: odd ones are padded by one pixel.
        self._enc_size = (self.width + self.width % 2, self.height + self.height % 2)
        self.frames = 0
        self.codec = None
        self._gen = None
        self._cv = None
        try:
            import imageio_ffmpeg

            self._gen = imageio_ffmpeg.write_frames(
                str(self.path), self._enc_size, fps=self.fps, codec="libx264", pix_fmt_in="rgb24",
                pix_fmt_out="yuv420p", quality=None, bitrate=None, macro_block_size=1,
                output_params=["-crf", "20", "-preset", "veryfast", "-movflags", "+faststart"],
                ffmpeg_log_level="error")
            self._gen.send(None)
            self.codec = "h264"
        except Exception as exc:  # no bundled ffmpeg, or it failed to start
            import cv2

            warnings.warn(f"H.264 through ffmpeg is not available ({exc}); writing MPEG-4 part 2 (mp4v) "
                          "with OpenCV instead, which some browsers do not play", RuntimeWarning, stacklevel=2)
            self._gen = None
            self._cv = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, self._enc_size)
            if not self._cv.isOpened():
                raise RuntimeError(f"could not open a video writer for {self.path}") from None
            self.codec = "mp4v"

    def write(self, image: np.ndarray) -> None:
        """Append one (height, width, 3) uint8 RGB frame."""
        if image.shape != (self.height, self.width, 3) or image.dtype != np.uint8:
            raise BadInput(f"frame must be ({self.height}, {self.width}, 3) uint8, got {image.shape} {image.dtype}")
        if self._enc_size != (self.width, self.height):
            image = np.pad(image, ((0, self._enc_size[1] - self.height), (0, self._enc_size[0] - self.width), (0, 0)),
                           mode="edge")
        if self._gen is not None:
            self._gen.send(np.ascontiguousarray(image))
        else:
            self._cv.write(np.ascontiguousarray(image[:, :, ::-1]))
        self.frames += 1

    def close(self) -> None:
        if self._gen is not None:
            gen, self._gen = self._gen, None
            gen.close()
        if self._cv is not None:
            cv, self._cv = self._cv, None
            cv.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
