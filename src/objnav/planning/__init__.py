"""objnav.planning"""
