# Main (wide) camera of iPhone models since 2018, as a 35 mm-equivalent focal length.
# Keys are Apple's model identifiers (Settings > General > About shows the name; the
# identifier is what OpenCap and iOS report, e.g. "iPhone13,3"). drakecap turns the
# figure into pixels for the video's long side (drakecap/camera.py); video
# stabilisation narrows the view by a few per cent, which this ignores.
# Sources: "Apple specs" = the model's Technical Specifications page on
# support.apple.com (listed at https://support.apple.com/en-us/docs/iphone), which
# give the main camera's focal length in 35 mm terms from iPhone 12 on; for the
# 2018-2019 models, whose pages give only the aperture, the figure is the
# FocalLengthIn35mmFilm tag their main camera writes into every photo (4.25 mm lens).
models:
  iPhone11,2: {name: iPhone XS, focal_35mm: 26, source: "EXIF FocalLengthIn35mmFilm"}
  iPhone11,4: {name: iPhone XS Max, focal_35mm: 26, source: "EXIF FocalLengthIn35mmFilm"}
  iPhone11,6: {name: iPhone XS Max (China), focal_35mm: 26, source: "EXIF FocalLengthIn35mmFilm"}
  iPhone11,8: {name: iPhone XR, focal_35mm: 26, source: "EXIF FocalLengthIn35mmFilm"}
  iPhone12,1: {name: iPhone 11, focal_35mm: 26, source: "EXIF FocalLengthIn35mmFilm"}
  iPhone12,3: {name: iPhone 11 Pro, focal_35mm: 26, source: "EXIF FocalLengthIn35mmFilm"}
  iPhone12,5: {name: iPhone 11 Pro Max, focal_35mm: 26, source: "EXIF FocalLengthIn35mmFilm"}
  iPhone13,1: {name: iPhone 12 mini, focal_35mm: 26, source: "Apple specs"}
  iPhone13,2: {name: iPhone 12, focal_35mm: 26, source: "Apple specs"}
  iPhone13,3: {name: iPhone 12 Pro, focal_35mm: 26, source: "Apple specs"}
  iPhone13,4: {name: iPhone 12 Pro Max, focal_35mm: 26, source: "Apple specs"}
  iPhone14,4: {name: iPhone 13 mini, focal_35mm: 26, source: "Apple specs"}
  iPhone14,5: {name: iPhone 13, focal_35mm: 26, source: "Apple specs"}
  iPhone14,2: {name: iPhone 13 Pro, focal_35mm: 26, source: "Apple specs"}
  iPhone14,3: {name: iPhone 13 Pro Max, focal_35mm: 26, source: "Apple specs"}
  iPhone14,7: {name: iPhone 14, focal_35mm: 26, source: "Apple specs"}
  iPhone14,8: {name: iPhone 14 Plus, focal_35mm: 26, source: "Apple specs"}
  iPhone15,2: {name: iPhone 14 Pro, focal_35mm: 24, source: "Apple specs"}
  iPhone15,3: {name: iPhone 14 Pro Max, focal_35mm: 24, source: "Apple specs"}
  iPhone15,4: {name: iPhone 15, focal_35mm: 26, source: "Apple specs"}
  iPhone15,5: {name: iPhone 15 Plus, focal_35mm: 26, source: "Apple specs"}
  iPhone16,1: {name: iPhone 15 Pro, focal_35mm: 24, source: "Apple specs"}
  iPhone16,2: {name: iPhone 15 Pro Max, focal_35mm: 24, source: "Apple specs"}
  iPhone17,3: {name: iPhone 16, focal_35mm: 26, source: "Apple specs"}
  iPhone17,4: {name: iPhone 16 Plus, focal_35mm: 26, source: "Apple specs"}
  iPhone17,1: {name: iPhone 16 Pro, focal_35mm: 24, source: "Apple specs"}
  iPhone17,2: {name: iPhone 16 Pro Max, focal_35mm: 24, source: "Apple specs"}
  iPhone17,5: {name: iPhone 16e, focal_35mm: 26, source: "Apple specs"}
