"""Episode videos: a recorder on the match hooks, composition, H.264 + AAC encoding."""
