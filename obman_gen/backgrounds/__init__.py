"""Background images: embedded photos + procedural images, image folders, LSUN LMDB databases."""
from obman_gen.backgrounds.library import BackgroundError, BackgroundLibrary, library_from_config
from obman_gen.backgrounds.sources import EmbeddedPhotos, ImageFolder, LSUNSource, ProceduralBackgrounds

__all__ = ["BackgroundError", "BackgroundLibrary", "EmbeddedPhotos", "ImageFolder", "LSUNSource",
           "ProceduralBackgrounds", "library_from_config"]
