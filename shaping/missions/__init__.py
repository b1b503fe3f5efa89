"""Missions built on the problems and strategies: the Earth-Moon CR3BP transfer of Taheri ch. 5."""
