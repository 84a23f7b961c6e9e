"""3D playback of results in the browser (meshcat): the scene, HTML export and a live server."""

from notc_pin.viewer.playback import *  # noqa: F403
from notc_pin.viewer.playback import __all__  # noqa: F401
