"""objnav.train"""
