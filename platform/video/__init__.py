"""Episode videos: a recorder on the match hooks, composition, H.264 + AAC encoding."""

FRAME_SIZE = (960, 540)  # a video's default frame, pixels: 16:9, the first person at 640x360
