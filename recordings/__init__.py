"""modescope recordings: the MCAP layout of the contract, reader, writer, plant simulator."""

__all__: list[str] = []
