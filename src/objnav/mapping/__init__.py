"""objnav.mapping"""
