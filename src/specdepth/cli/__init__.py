"""specdepth.cli"""
