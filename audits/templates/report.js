window.addEventListener('load',function(){var im=document.images,ok=0;
for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0){ok++;}}
document.body.dataset.figuresLoaded=String(ok);document.body.dataset.figuresTotal=String(im.length);});