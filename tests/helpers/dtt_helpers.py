"""diaggui (DTT) XML files for the reference tests, in the LIGO_LW layout dttxml reads.

dttxml has no writer; these files follow the layout of diaggui's own (a ``LIGO_LW`` of
``Type="TransferFunction"`` per result, little-endian base64 streams) and the tests read
them back with dttxml before using them.
"""

from __future__ import annotations

import base64
import warnings
from collections.abc import Sequence
from types import ModuleType

import numpy as np

_HEAD = """<?xml version="1.0"?>
<LIGO_LW Name="Diagnostics Test">
  <LIGO_LW Name="Header" Type="Global">
    <Param Name="Flag" Type="string">TestParameters</Param>
    <Param Name="TestType" Type="string">SineResponse</Param>
    <Time Name="TestTime" Type="GPS">1400000000.0</Time>
  </LIGO_LW>
"""


def _result(
    index: int, subtype: int, channel_a: str, channels_b: Sequence[str], n: int, stream: bytes
) -> str:
    b_params = "".join(
        f'    <Param Name="ChannelB[{i}]" Type="string" Unit="channel">{c}</Param>\n'
        for i, c in enumerate(channels_b)
    )
    kind = "floatComplex" if subtype in (0, 1, 3, 4) else "float"
    return f"""  <LIGO_LW Name="Result[{index}]" Type="TransferFunction">
    <Param Name="Flag" Type="string">Result</Param>
    <Param Name="Subtype" Type="int">{subtype}</Param>
    <Time Name="t0" Type="GPS">1400000000.0</Time>
    <Param Name="BW" Type="double" Unit="Hz">0.1</Param>
    <Param Name="Window" Type="int">1</Param>
    <Param Name="AverageType" Type="int">0</Param>
    <Param Name="Averages" Type="int">10</Param>
    <Param Name="N" Type="int">{n}</Param>
    <Param Name="M" Type="int">{len(channels_b)}</Param>
    <Param Name="ChannelA" Type="string" Unit="channel">{channel_a}</Param>
{b_params}    <Array Type="{kind}">
      <Dim>{n}</Dim>
      <Dim>{len(channels_b) + 1}</Dim>
      <Stream Encoding="LittleEndian,base64">{base64.b64encode(stream).decode()}</Stream>
    </Array>
  </LIGO_LW>
"""


def dtt_xml(
    freq_hz: np.ndarray,
    channel_a: str,
    responses: dict[str, np.ndarray],
    coherence: dict[str, np.ndarray] | None = None,
) -> bytes:
    """A DTT file with the transfer functions ``responses[B]`` = B/A (and coherences).

    ``freq_hz`` of shape (n,); each response (n,) complex; each coherence (n,) in 0..1.
    """
    names = list(responses)
    n = freq_hz.size
    tf = np.concatenate([freq_hz.astype(complex)] + [responses[b] for b in names])
    body = _result(0, 3, channel_a, names, n, tf.astype("<c8").tobytes())
    if coherence is not None:
        coh = np.concatenate([freq_hz] + [coherence[b] for b in names])
        body += _result(1, 5, channel_a, names, n, coh.astype("<f4").tobytes())
    return (_HEAD + body + "</LIGO_LW>\n").encode()


def dtt_xml_without_transfer_functions(freq_hz: np.ndarray, channel_a: str) -> bytes:
    """A DTT file holding one power spectrum and no transfer function."""
    n = freq_hz.size
    psd = np.ones(n, dtype="<f4")
    body = f"""  <LIGO_LW Name="Result[0]" Type="Spectrum">
    <Param Name="Flag" Type="string">Result</Param>
    <Param Name="Subtype" Type="int">1</Param>
    <Param Name="f0" Type="double" Unit="Hz">0</Param>
    <Param Name="df" Type="double" Unit="Hz">{float(freq_hz[1] - freq_hz[0])}</Param>
    <Time Name="t0" Type="GPS">1400000000.0</Time>
    <Param Name="BW" Type="double" Unit="Hz">0.1</Param>
    <Param Name="Window" Type="int">1</Param>
    <Param Name="AverageType" Type="int">0</Param>
    <Param Name="Averages" Type="int">10</Param>
    <Param Name="N" Type="int">{n}</Param>
    <Param Name="M" Type="int">1</Param>
    <Param Name="ChannelA" Type="string" Unit="channel">{channel_a}</Param>
    <Array Type="float">
      <Dim>{n}</Dim>
      <Stream Encoding="LittleEndian,base64">{base64.b64encode(psd.tobytes()).decode()}</Stream>
    </Array>
  </LIGO_LW>
"""
    return (_HEAD + body + "</LIGO_LW>\n").encode()


def dttxml() -> ModuleType:
    """The dttxml package (its dependency ``declarative`` warns at import about Python 2)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import dttxml as module
    assert isinstance(module, ModuleType)
    return module
