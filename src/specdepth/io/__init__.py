"""specdepth.io"""
