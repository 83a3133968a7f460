"""specdepth.geometry"""
